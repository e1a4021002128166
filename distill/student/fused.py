"""The ``fused`` backend's evaluation of one level (distill/student/backend.py): an Estimator's backbone, heads,
predictions and upsampling and, at level 2, the first conv of each context net; the same parameters and the same
function as the reference backend's, with fewer and larger convs.

Every conv that reads a dense concatenation is a sum over the concatenation's sources (fused_graph.py). All the
convs reading the estimator input x (the backbone's first layer, every later layer, the prediction convs and, at
level 2, the context nets' first convs) run as ONE conv on x (e.g. 572 -> 3·128 + 96 + 3·(64 + 32 + 1 or 2) + 3·128
channels), and each later source as one conv for all its consumers. This never builds the dense concatenations
(x is 500-700 channels, copied by 9 concatenations and re-read by 12 convs per level) and replaces the 1-2-channel
prediction convs over 600+ channels (slow: oneDNN is inefficient with so few outputs) by a few extra output
channels of the big conv. The learned upsampling of ζ is split the same way (fused_up.py). Results equal the
reference backend's up to float summation order (tests/student/test_dwarf.py).
"""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import nn

from distill.student.fused_cache import Stacked, StackedCache, channels_last
from distill.student.fused_graph import NAMES, Consumer, LevelGraph, Source, conv_of, level_graph
from distill.student.fused_up import ZetaUp


def first_convs(context: nn.ModuleDict | None) -> dict[str, nn.Conv2d] | None:
    """Head name -> the conv of its context net that reads ζ (evaluated with the heads), or None."""
    return None if context is None else {n: context[n].net[0][0] for n in NAMES}


def fusable(est: nn.Module, context: nn.ModuleDict | None = None) -> bool:
    """True when every conv that reads a concatenation (the backbone's and heads' layers, the prediction convs and
    the first conv of each context net) is a plain 3×3, stride 1, padding 1, dilation 1 conv with a bias."""
    convs = [conv_of(m) for h in est.heads.values() for m in h.layers] + list(est.preds.values())
    convs += [conv_of(m) for m in est.backbone.layers]
    convs += list((first_convs(context) or {}).values())
    return all(c.kernel_size == (3, 3) and c.stride == (1, 1) and c.padding == (1, 1) and c.dilation == (1, 1)
               and c.groups == 1 and c.bias is not None for c in convs)


class BlockSums:
    """The consumers' pre-activations summed in one block (LevelGraph.blockwise, no autograd): x's conv output,
    every consumer's share of x with its bias, is the block; each later source adds its shares as ONE in-place add
    of its contiguous channel run (not per-consumer adds of 1-2-channel strided slices, which cost as much as the
    convs at level 2)."""

    def __init__(self) -> None:
        self.block: torch.Tensor | None = None

    def add(self, src: Source, shares: torch.Tensor) -> None:
        if self.block is None:
            self.block = shares
        else:
            self.block[:, src.block].add_(shares)

    def pre(self, c: Consumer) -> torch.Tensor:
        """c's pre-activation B×cout×h×w, complete once all its sources are added."""
        return self.block[:, c.channels]


class ShareSums:
    """The consumers' pre-activations as separate sums, share by share in source order (autograd, or consumers
    that are not one block). A source's output is cut by one split, not a slice per consumer: each slice's backward
    writes a zero-filled gradient of the whole output (15 of 2×260×32×80 per tiny step at 320×128) and sums them;
    split's backward is one concatenation."""

    def __init__(self, graph: LevelGraph) -> None:
        self.sums: list[torch.Tensor | None] = [None] * len(graph.consumers)

    def add(self, src: Source, shares: torch.Tensor) -> None:
        for r, piece in zip(src.reads, torch.split(shares, src.splits, 1), strict=True):
            i = r.consumer.index
            self.sums[i] = piece if self.sums[i] is None else self.sums[i] + piece

    def pre(self, c: Consumer) -> torch.Tensor:
        """c's pre-activation B×cout×h×w, complete once all its sources are added."""
        return self.sums[c.index]


class FusedLevel(nn.Module):
    """Level evaluation of Estimator ``est`` and, with ``context`` (the level-2 ContextNets), of its context
    residual, over est's sources (fused_graph.py) with est's and the nets' own parameters (it holds no others).

    forward(x: B×cin×h×w) -> (sf B×4×h×w, prior None or (sf↑, ζ↑) B×4×2h×2w in x's memory layout): the reference
    backend's ``est(x)`` followed, with context, by ``sf + context_residual(context, zetas)``. Without autograd the
    stacked weights come from ``cache`` (fused_cache.py). Needs ``fusable(est, context)``.
    """

    def __init__(self, est: nn.Module, context: nn.ModuleDict | None = None) -> None:
        super().__init__()
        if not fusable(est, context):
            raise ValueError("the estimator has a conv that reads a concatenation and is not a plain 3x3 conv")
        self.est, self.context = est, context
        self.graph = level_graph(est, first_convs(context))
        self.zeta_up = ZetaUp(est.up_feat, self.graph) if est.up_feat is not None else None
        self.cache = StackedCache()

    def forward(self, x: torch.Tensor):
        """x: B×cin×h×w -> (sf B×4×h×w, prior): backbone, heads, predictions, context nets, upsampling."""
        g, est = self.graph, self.est
        sums = BlockSums() if g.blockwise and not torch.is_grad_enabled() else ShareSums(g)
        values = {"x": x}  # source name -> its tensor B×width×h×w
        self.feed(g.input, x, sums)  # x's share of every conv that reads it
        for src in g.backbone:  # the shared backbone: each layer's output feeds the later layers and every head
            values[src.name] = self.produce(src, sums)
        for n in NAMES:  # the heads' layers: each output feeds the head's later layers, prediction and context conv
            for src in g.heads[n]:
                values[src.name] = self.produce(src, sums)
        preds = {n: sums.pre(g.preds[n]) for n in NAMES}  # the prediction convs on ζ: B×1, B×1, B×2 ×h×w
        sf = torch.cat([preds[n] for n in NAMES], 1)
        if self.context is not None:  # the context nets after their first conv: the residual B×4×h×w
            sf = sf + torch.cat([self.context[n].net[1:](F.leaky_relu(sums.pre(g.contexts[n]), 0.1)) for n in NAMES], 1)
        if est.up_sf is None:
            return sf, None
        # the transposed convs of strided slices come out NCHW: in x's layout, so the next level's input stays in it
        fmt = torch.channels_last if channels_last(x) else torch.contiguous_format
        sf_up = torch.cat([est.up_sf[n](preds[n]) for n in NAMES], 1)  # sf↑ B×4×2h×2w
        zeta_up = self.zeta_up(values, self.weights)  # ζ↑ B×4×2h×2w
        return sf, (sf_up.contiguous(memory_format=fmt), zeta_up.contiguous(memory_format=fmt))

    def produce(self, src: Source, sums: BlockSums | ShareSums) -> torch.Tensor:
        """src (a layer's output): LeakyReLU(0.1) of its producer's summed pre-activation, fed to its consumers;
        on a channels_last block a dense channels_last tensor."""
        value = F.leaky_relu(sums.pre(src.producer), 0.1)
        self.feed(src, value, sums)
        return value

    def feed(self, src: Source, value: torch.Tensor, sums: BlockSums | ShareSums) -> None:
        """Add src's shares to its consumers' sums: one conv of value (src's B×width×h×w) by src's stacked weights."""
        if src.reads:
            weight, bias = self.weights(src.name, src.params(), src.weights, value)
            sums.add(src, F.conv2d(value, weight, bias, padding=1))

    def weights(self, key: str, params: list[nn.Parameter], stack: Callable[[], Stacked],
                like: torch.Tensor) -> Stacked:
        """``stack()``, the stacked (weight, bias) ``key``: built anew with autograd on (the gradients reach the
        parameters) and while torch.compile traces (the compiled graph stacks them), else from the cache."""
        # under torch.compile the cache's comparisons broke the graph at every estimator: 148 graphs for tiny instead
        # of 2, recompiles up to dynamo's limit, and a compiled bf16 forward at 128x256 of 0.090 s against 0.045 s
        # with the cache bypassed (dev VM; tests/student/test_compile.py)
        if torch.is_grad_enabled() or torch.compiler.is_compiling():
            return stack()
        return self.cache.get(key, params, stack, like)
