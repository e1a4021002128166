"""RAFT-Stereo's multi-level update block: three 3×3 ConvGRUs at 1/2^K, 1/2^(K+1), 1/2^(K+2) (``gru08``, ``gru16``,
``gru32``, each 128 hidden channels), the motion encoder, the flow head and the upsampling-mask head.

A GRU step adds the context terms (cz, cr, cq, precomputed once from the context features) inside its gates:
z = σ(conv_z[h, x] + cz), r = σ(conv_r[h, x] + cr), q = tanh(conv_q[r·h, x] + cq), h ← (1−z)·h + z·q, where x is the
concatenation of the level's inputs: gru32 ← pool(h16); gru16 ← pool(h08) (+ up(h32) with 3 levels); gru08 ← motion
features (+ up(h16) with 2 or 3 levels). pool = 3×3 average, stride 2, pad 1; up = bilinear (align_corners) to the
finer grid. Within one call the order is 32 → 16 → 08. All three GRUs exist whatever the level count, as in the
released files.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from distill.teachers.raft.update import FlowHead, MotionEncoder

HIDDEN = 128


class ContextGRU(nn.Module):
    def __init__(self, hidden: int, inputs: int) -> None:
        super().__init__()
        self.convz = nn.Conv2d(hidden + inputs, hidden, 3, padding=1)
        self.convr = nn.Conv2d(hidden + inputs, hidden, 3, padding=1)
        self.convq = nn.Conv2d(hidden + inputs, hidden, 3, padding=1)

    def forward(self, h: torch.Tensor, ctx: list[torch.Tensor], *xs: torch.Tensor) -> torch.Tensor:
        cz, cr, cq = ctx
        x = torch.cat(xs, dim=1)
        hx = torch.cat([h, x], dim=1)
        z = torch.sigmoid(self.convz(hx) + cz)
        r = torch.sigmoid(self.convr(hx) + cr)
        q = torch.tanh(self.convq(torch.cat([r * h, x], dim=1)) + cq)
        return (1 - z) * h + z * q


def pool2x(x: torch.Tensor) -> torch.Tensor:
    return F.avg_pool2d(x, 3, stride=2, padding=1)


def up_to(x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    return F.interpolate(x, like.shape[2:], mode="bilinear", align_corners=True)


class MultiUpdateBlock(nn.Module):
    """(hidden states per level, context terms per level, corr, flow) → updated states, mask logits, Δflow."""

    def __init__(self, levels: int, corr_channels: int, factor: int) -> None:
        super().__init__()
        self.levels = levels
        self.encoder = MotionEncoder(corr_channels, small=False, widths=(64, 64, 64, 64, 126))
        self.gru08 = ContextGRU(HIDDEN, 128 + HIDDEN * (levels > 1))
        self.gru16 = ContextGRU(HIDDEN, HIDDEN * (levels == 3) + HIDDEN)
        self.gru32 = ContextGRU(HIDDEN, HIDDEN)
        self.flow_head = FlowHead(HIDDEN, 256)
        self.mask = nn.Sequential(nn.Conv2d(HIDDEN, 256, 3, padding=1), nn.ReLU(inplace=True),
                                  nn.Conv2d(256, factor * factor * 9, 1))

    def coarse(self, net: list[torch.Tensor], ctx: list[list[torch.Tensor]], with32: bool) -> list[torch.Tensor]:
        """The slow-fast extra step: gru32 (if ``with32``) then gru16, without gru08 or the heads."""
        net = list(net)
        if with32:
            net[2] = self.gru32(net[2], ctx[2], pool2x(net[1]))
        if self.levels == 3:
            net[1] = self.gru16(net[1], ctx[1], pool2x(net[0]), up_to(net[2], net[1]))
        else:
            net[1] = self.gru16(net[1], ctx[1], pool2x(net[0]))
        return net

    def forward(self, net: list[torch.Tensor], ctx: list[list[torch.Tensor]], corr: torch.Tensor,
                flow: torch.Tensor) -> tuple[list[torch.Tensor], torch.Tensor, torch.Tensor]:
        net = self.coarse(net, ctx, with32=self.levels == 3) if self.levels > 1 else list(net)
        motion = self.encoder(flow, corr)
        if self.levels > 1:
            net[0] = self.gru08(net[0], ctx[0], motion, up_to(net[1], net[0]))
        else:
            net[0] = self.gru08(net[0], ctx[0], motion)
        return net, 0.25 * self.mask(net[0]), self.flow_head(net[0])
