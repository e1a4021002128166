"""ζ↑ of a fused level (fused.py): cat over heads of ``up_feat[head](ζ_head)``, from ζ's sources, never building ζ.

A transposed conv is linear in its input channels too. Each source shared by all heads' ζ (x and the backbone
outputs) runs one transposed conv whose outputs are the heads' stacked (one weight slice per head, side by side);
the biases go with the first of them. The heads' own sources (their layers' outputs) of all heads run as one
grouped transposed conv, groups = heads, outputs padded to the widest head, instead of k small calls per head,
which run on a slow non-oneDNN path.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F
from torch import nn

from distill.student.fused_cache import Stacked
from distill.student.fused_graph import NAMES, LevelGraph

Weights = Callable[[str, list[nn.Parameter], Callable[[], Stacked], torch.Tensor], Stacked]  # FusedLevel.weights


class ZetaUp:
    """``__call__(values, weights)`` -> ζ↑ B×Σn×2h×2w [ζD1↑, ζD2↑, ζF↑] from ``values`` (source name -> B×w×h×w).

    shared: per shared source, (its name, [(head, input offset, width)] per head); own: per head, [(source name,
    input offset, width)] of its own sources; keep: the channels of the grouped conv's padded output that are real.
    """

    def __init__(self, up_feat: nn.ModuleDict, graph: LevelGraph) -> None:
        self.up_feat = up_feat
        parts = {n: _offsets(graph, n) for n in NAMES}
        heads = {s.name for n in NAMES for s in graph.heads[n]}
        self.shared = [(s, [(n, off, w) for n in NAMES for s2, off, w in parts[n] if s2 == s])
                       for s, _, _ in parts[NAMES[0]] if s not in heads]
        self.own = [[(s, off, w) for s, off, w in parts[n] if s in heads] for n in NAMES]
        self.widest = max(up_feat[n].out_channels for n in NAMES)
        self.keep = [g * self.widest + i for g, n in enumerate(NAMES) for i in range(up_feat[n].out_channels)]

    def __call__(self, values: dict[str, torch.Tensor], weights: Weights) -> torch.Tensor:
        out = None
        for i, (name, reads) in enumerate(self.shared):
            convs = [(self.up_feat[n], off, w) for n, off, w in reads]
            wt, b = weights(f"up:{name}", _params(c for c, _, _ in convs), lambda convs=convs: (
                torch.cat([c.weight[off : off + w] for c, off, w in convs], 1),
                torch.cat([c.bias for c, _, _ in convs])), values[name])
            q = F.conv_transpose2d(values[name], wt, b if i == 0 else None, stride=2, padding=1)
            out = q if out is None else out + q
        if not self.own[0]:
            return out
        own = torch.cat([values[s] for reads in self.own for s, _, _ in reads], 1)
        wt, b = weights("up:own", _params(self.up_feat[n] for n in NAMES), self._own_weights, own)
        q = F.conv_transpose2d(own, wt, b if out is None else None, stride=2, padding=1, groups=len(NAMES))
        own_up = q if len(self.keep) == q.shape[1] else q[:, self.keep]
        return own_up if out is None else out + own_up

    def _own_weights(self) -> Stacked:
        """The grouped conv's (weight Σw×widest×4×4, bias 3·widest): per head its own sources' slices, padded."""
        ups = [self.up_feat[n] for n in NAMES]
        pad = [self.widest - u.out_channels for u in ups]
        weight = torch.cat([F.pad(torch.cat([u.weight[off : off + w] for _, off, w in reads], 0), (0, 0, 0, 0, 0, p))
                            for u, reads, p in zip(ups, self.own, pad, strict=True)], 0)
        bias = torch.cat([F.pad(u.bias, (0, p)) for u, p in zip(ups, pad, strict=True)])
        return weight, bias


def _offsets(graph: LevelGraph, head: str) -> list[tuple[str, int, int]]:
    """(source name, offset in ζ, width) of each source of the head's ζ."""
    out, offset = [], 0
    for s in graph.zetas[head]:
        out.append((s.name, offset, s.width))
        offset += s.width
    return out


def _params(convs) -> list[nn.Parameter]:
    return [p for c in convs for p in (c.weight, c.bias)]
