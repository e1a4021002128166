"""The ``fused`` backend's evaluation of one level: an Estimator's three heads and, at level 2, the first conv
of each context net (same parameters, same function, fewer and larger convs; distill/student/backend.py).

Every 3×3 conv of a head reads ``cat(x, h1, ..., h_j)`` (dense) and is linear in its input channels, so it equals
``conv(x, W[:, x-part]) + conv(h1, W[:, h1-part]) + ...`` plus its bias. All the x-parts of all heads (layer 1,
the later layers, the prediction conv and, at level 2, the first conv of each context net) run as ONE conv on
x (e.g. 572 -> 3·64 + 3·32 + 4 + 3·128 channels), and each h_i feeds one conv per head for everything that reads
it. This never materialises the dense concatenations (x is 500-700 channels and was copied by 9 concatenations
and re-read by 12 convs per level) and replaces the 1-2-channel prediction convs over 600+ channels (slow: oneDNN
is inefficient with so few outputs) by a few extra output channels of the big conv. The learned upsampling of ζ
(transposed convs) is split the same way. Results equal the reference backend up to float summation order (a
test).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from distill.student.estimator import HEADS

NAMES = tuple(name for name, _ in HEADS)


def fused_level(est: nn.Module, x: torch.Tensor, context: nn.ModuleDict | None = None):
    """Level estimate of est on x (B×C×h×w) and, with context (the level-2 ContextNets), its context residual
    added: (sf B×4×h×w, prior None or (sf↑, ζ↑) B×4×2h×2w in x's memory layout), as the reference backend's
    ``est(x)`` followed by ``sf + context_residual(context, zetas)``. Needs ``fusable(est, context)``."""
    firsts = _first_convs(context)
    preds, zeta_up, first_out = fused_estimator(est, x, NAMES, firsts)
    sf = torch.cat([preds[n] for n in NAMES], 1)
    if context is not None:
        sf = sf + torch.cat([_after_first(context[n], first_out[n]) for n in NAMES], 1)
    if est.up_sf is None:
        return sf, None
    # the transposed convs of strided slices come out NCHW: in x's layout, so the next level's input stays in it
    fmt = torch.channels_last if _cl(x) else torch.contiguous_format
    sf_up = torch.cat([est.up_sf[n](preds[n]) for n in NAMES], 1)
    return sf, (sf_up.contiguous(memory_format=fmt), zeta_up.contiguous(memory_format=fmt))


def _first_convs(context: nn.ModuleDict | None) -> dict[str, nn.Conv2d] | None:
    """Head name -> the conv of its context net that reads ζ (evaluated with the heads), or None."""
    return None if context is None else {n: context[n].net[0][0] for n in NAMES}


def _after_first(net: nn.Module, pre: torch.Tensor) -> torch.Tensor:
    """A ContextNet given its first conv's output ``pre`` (pre-activation, bias included)."""
    return net.net[1:](F.leaky_relu(pre, 0.1))


def _cl(x: torch.Tensor) -> bool:
    return x.dim() == 4 and x.is_contiguous(memory_format=torch.channels_last)


def _conv(layer: nn.Module) -> nn.Conv2d:
    return layer[0] if isinstance(layer, nn.Sequential) else layer


def fusable(est: nn.Module, context: nn.ModuleDict | None = None) -> bool:
    """True when every conv a head runs on its inputs (and the first conv of each context net) is a plain 3×3,
    stride 1, padding 1, dilation 1 conv."""
    convs = [_conv(m) for h in est.heads.values() for m in h.layers] + list(est.preds.values())
    convs += [_conv(m) for m in est.backbone.layers]
    convs += list((_first_convs(context) or {}).values())
    return all(c.kernel_size == (3, 3) and c.stride == (1, 1) and c.padding == (1, 1) and c.dilation == (1, 1)
               and c.groups == 1 and c.bias is not None for c in convs)


def _stacked(est: nn.Module, key, rs, build, like: torch.Tensor):
    """The stacked (weight, bias) of one source's conv. Without autograd (and outside torch.compile) they are
    cached on est (keyed by the parameters' versions, so an optimizer step or load_state_dict invalidates them):
    building them is a strided copy of the weights that costs as much as a small conv on every call."""
    # under torch.compile the cache's data-pointer comparison broke the graph at every estimator: 148 graphs for
    # tiny instead of 2, recompiles up to dynamo's limit, and a compiled bf16 forward at 128x256 of 0.090 s against
    # 0.045 s with the cache bypassed (dev VM; tests/student/test_compile.py). The compiled graph stacks itself
    if torch.is_grad_enabled() or torch.compiler.is_compiling():
        return build()
    params = [p for c, _, _ in rs for p in (c.conv.weight, c.conv.bias)]
    # under CPU autocast the cast copy is cached too (autocast would re-cast the stacked weights on every call)
    cast = torch.get_autocast_dtype("cpu") if like.device.type == "cpu" and torch.is_autocast_enabled("cpu") else None
    stamp = tuple((p.data_ptr(), p._version) for p in params) + (like.device, _cl(like), cast)
    cache = est.__dict__.setdefault("_fused_cache", {})
    hit = cache.get(key)
    if hit is None or hit[0] != stamp:
        w, b = build()
        fmt = torch.channels_last if _cl(like) else torch.contiguous_format
        if cast is not None:
            w, b = w.to(cast), b.to(cast)
        hit = (stamp, (w.contiguous(memory_format=fmt), b.contiguous()))
        cache[key] = hit
    return hit[1]


class _Up:
    """Adapter so _stacked sees a transposed conv's weight and bias as ``.conv``."""

    def __init__(self, conv: nn.ConvTranspose2d) -> None:
        self.conv = conv


class _Consumer:
    """A 3×3 conv reading a concatenation of sources: parts = [(source id, input-channel offset, width)]."""

    def __init__(self, conv: nn.Conv2d, parts: list[tuple[str, int, int]], act: bool) -> None:
        self.conv, self.parts, self.act = conv, parts, act
        self.acc: torch.Tensor | None = None
        self.pending = len(parts)


def fused_estimator(est: nn.Module, x0: torch.Tensor, names: tuple[str, ...], extra: dict[str, nn.Conv2d] | None):
    """Run est (backbone and heads) on its input x0 (B×C×h×w) as a DAG of convs over *sources*: x0, the backbone
    outputs b1..bm, each head's h1..hk. Each source is read by ONE conv that computes its share of every consumer
    reading it; a consumer's output is the sum of its shares (its bias goes with its first source).

    Returns (preds: name -> B×n×h×w, feat_up: B×4×2h×2w or None, extra_out: name -> pre-activation output of
    ``extra[name]`` applied to head name's ζ, bias included).
    """
    dense = est.backbone.dense
    widths: dict[str, int] = {"x0": x0.shape[1]}
    consumers: dict[str, _Consumer] = {}  # keyed by the source it produces (or pred:/extra: name)

    def concat(srcs: list[str]) -> list[tuple[str, int, int]]:
        out, o = [], 0
        for s in srcs:
            out.append((s, o, widths[s]))
            o += widths[s]
        return out

    srcs = ["x0"]
    for j, layer in enumerate(est.backbone.layers):
        reads = srcs if dense else [srcs[-1]]
        consumers[f"b{j}"] = _Consumer(_conv(layer), concat(reads), True)
        widths[f"b{j}"] = _conv(layer).out_channels
        srcs = srcs + [f"b{j}"]
    backbone_out = srcs if dense else [srcs[-1]]
    zeta_srcs = {}
    for n in names:
        hs = list(backbone_out)
        for j, layer in enumerate(est.heads[n].layers):
            reads = hs if dense else [hs[-1]]
            consumers[f"{n}/h{j}"] = _Consumer(_conv(layer), concat(reads), True)
            widths[f"{n}/h{j}"] = _conv(layer).out_channels
            hs = hs + [f"{n}/h{j}"]
        zeta_srcs[n] = hs if dense else [hs[-1]]
        consumers[f"pred:{n}"] = _Consumer(est.preds[n], concat(zeta_srcs[n]), False)
        if extra and n in extra:
            consumers[f"extra:{n}"] = _Consumer(extra[n], concat(zeta_srcs[n]), False)
    readers: dict[str, list[tuple[_Consumer, int, int]]] = {}
    for c in consumers.values():
        for s, off, w in c.parts:
            readers.setdefault(s, []).append((c, off, w))

    values = {"x0": x0}
    glob = list(consumers.values())
    offsets, o = {}, 0
    for c in glob:
        offsets[id(c)] = o
        o += c.conv.out_channels
    pos = {id(c): i for i, c in enumerate(glob)}
    block = not torch.is_grad_enabled() and len(readers.get("x0", [])) == len(glob)
    for rs in readers.values():  # every source's readers must be one contiguous run of the global order
        idx = [pos[id(c)] for c, _, _ in rs]
        block = block and idx == list(range(idx[0], idx[0] + len(idx)))
    acc = None
    order = ["x0"] + [k for k in consumers if ":" not in k]  # producers are listed in topological order
    for s in order:
        if s != "x0":
            c = consumers[s]
            if block:
                c.acc = acc[:, offsets[id(c)] : offsets[id(c)] + c.conv.out_channels]
            values[s] = F.leaky_relu(c.acc, 0.1)  # on a channels_last block: a dense channels_last result
        rs = readers.get(s, [])
        if not rs:
            continue
        weight, bias = _stacked(est, ("conv", s, extra is not None), rs, lambda rs=rs, s=s: (
            torch.cat([c.conv.weight[:, off : off + w] for c, off, w in rs], 0),
            torch.cat([c.conv.bias if c.parts[0][0] == s else c.conv.bias.new_zeros(c.conv.out_channels)
                       for c, _, _ in rs])), values[s])
        y = F.conv2d(values[s], weight, bias, padding=1)
        if block:
            # without autograd, y_x0 holds every consumer (global order) and is the accumulator; each later
            # source adds its share as ONE in-place add of a contiguous channel block (not per-consumer adds of
            # 1-2-channel strided slices, which cost as much as the convs at level 2)
            if acc is None:
                acc = y
            else:
                lo = offsets[id(rs[0][0])]
                acc[:, lo : lo + y.shape[1]].add_(y)
            continue
        # one split, not a slice per consumer: each slice's backward writes a zero-filled gradient of all of y
        # (15 of 2×260×32×80 per tiny step at 320×128) and sums them; split's backward is one concatenation
        for (c, _, _), piece in zip(rs, torch.split(y, [c.conv.out_channels for c, _, _ in rs], 1), strict=True):
            c.acc = piece if c.acc is None else c.acc + piece
    if block:
        for k in consumers:
            if ":" in k:
                c = consumers[k]
                c.acc = acc[:, offsets[id(c)] : offsets[id(c)] + c.conv.out_channels]
    preds = {n: consumers[f"pred:{n}"].acc for n in names}
    extra_out = {n: consumers[f"extra:{n}"].acc for n in names if f"extra:{n}" in consumers}
    feat_up = None
    if est.up_feat is not None:
        feat_up = _fused_up(est, names, values, concat, zeta_srcs)
    return preds, feat_up, extra_out


def _fused_up(est, names, values, concat, zeta_srcs) -> torch.Tensor:
    """cat over heads of up_feat[name](ζ_name) without building ζ: sources shared by all heads (x0, b*) in one
    transposed conv (outputs stacked), each head's own sources per head."""
    ups = [est.up_feat[n] for n in names]
    parts = {n: concat(zeta_srcs[n]) for n in names}
    shared = [s for s, _, _ in parts[names[0]] if "/" not in s]
    out = None
    for s in shared:
        rs = [(_Up(u), off, wd) for u, n in zip(ups, names, strict=True) for s2, off, wd in parts[n] if s2 == s]
        w, b = _stacked(est, ("up", s), rs, lambda rs=rs: (
            torch.cat([c.conv.weight[off : off + wd] for c, off, wd in rs], 1),
            torch.cat([c.conv.bias for c, _, _ in rs])), values[s])
        q = F.conv_transpose2d(values[s], w, b if s == shared[0] else None, stride=2, padding=1)
        out = q if out is None else out + q
    # each head's own sources (h1..hk) of all heads: one grouped transposed conv (groups = heads, outputs padded
    # to the widest head) instead of k small calls per head, which run on a slow non-oneDNN path
    own = {n: [(s, off, wd) for s, off, wd in parts[n] if "/" in s] for n in names}
    if not own[names[0]]:
        return out
    nmax = max(u.out_channels for u in ups)
    hcat = torch.cat([values[s] for n in names for s, _, _ in own[n]], 1)
    rs = [(_Up(u), off, wd) for u, n in zip(ups, names, strict=True) for _, off, wd in own[n]]
    w, b = _stacked(est, ("up-own",), rs, lambda: (
        torch.cat([F.pad(torch.cat([u.weight[off : off + wd] for _, off, wd in own[n]], 0),
                         (0, 0, 0, 0, 0, nmax - u.out_channels)) for u, n in zip(ups, names, strict=True)], 0),
        torch.cat([F.pad(u.bias, (0, nmax - u.out_channels)) for u in ups])), hcat)
    q = F.conv_transpose2d(hcat, w, b if out is None else None, stride=2, padding=1, groups=len(names))
    keep = [g * nmax + i for g, u in enumerate(ups) for i in range(u.out_channels)]
    own_cat = q if len(keep) == q.shape[1] else q[:, keep]
    return own_cat if out is None else out + own_cat
