"""The update blocks: motion encoder, ConvGRU, flow head and (RAFT only) the upsampling-mask head.

GRU step with x the input and [·,·] channel concatenation: z = σ(conv_z[h, x]), r = σ(conv_r[h, x]),
q = tanh(conv_q[r·h, x]), h ← (1−z)·h + z·q. RAFT runs it twice per update, 1×5 then 5×1 kernels (hidden 128);
RAFT-small once with 3×3 kernels (hidden 96).
"""

from __future__ import annotations

import torch
from torch import nn


class GRUStep(nn.Module):
    def __init__(self, hidden: int, inputs: int, kernel: tuple[int, int]) -> None:
        super().__init__()
        pad = (kernel[0] // 2, kernel[1] // 2)
        self.convz = nn.Conv2d(hidden + inputs, hidden, kernel, padding=pad)
        self.convr = nn.Conv2d(hidden + inputs, hidden, kernel, padding=pad)
        self.convq = nn.Conv2d(hidden + inputs, hidden, kernel, padding=pad)

    def forward(self, h: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        hx = torch.cat([h, x], dim=1)
        z = torch.sigmoid(self.convz(hx))
        r = torch.sigmoid(self.convr(hx))
        q = torch.tanh(self.convq(torch.cat([r * h, x], dim=1)))
        return (1 - z) * h + z * q


class SepConvGRU(nn.Module):
    """A horizontal (1×5) then a vertical (5×1) GRU step; parameters convz1..convq1, convz2..convq2."""

    def __init__(self, hidden: int = 128, inputs: int = 256) -> None:
        super().__init__()
        self.horizontal = GRUStep(hidden, inputs, (1, 5))
        self.vertical = GRUStep(hidden, inputs, (5, 1))

    def forward(self, h: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
        return self.vertical(self.horizontal(h, x), x)


class MotionEncoder(nn.Module):
    """corr → convc1 (→ convc2), flow → convf1 → convf2; conv over both; output [features, flow]."""

    def __init__(self, corr_channels: int, small: bool,
                 widths: tuple[int, int | None, int, int, int] | None = None) -> None:
        """``widths`` = (convc1, convc2 or None, convf1, convf2, conv) outputs; RAFT's or RAFT-small's by default."""
        super().__init__()
        c1, c2, f1, f2, out = widths or ((96, None, 64, 32, 80) if small else (256, 192, 128, 64, 126))
        self.convc1 = nn.Conv2d(corr_channels, c1, 1)
        self.convc2 = None if c2 is None else nn.Conv2d(c1, c2, 3, padding=1)
        self.convf1 = nn.Conv2d(2, f1, 7, padding=3)
        self.convf2 = nn.Conv2d(f1, f2, 3, padding=1)
        self.conv = nn.Conv2d((c2 or c1) + f2, out, 3, padding=1)

    def forward(self, flow: torch.Tensor, corr: torch.Tensor) -> torch.Tensor:
        cor = torch.relu(self.convc1(corr))
        if self.convc2 is not None:
            cor = torch.relu(self.convc2(cor))
        flo = torch.relu(self.convf2(torch.relu(self.convf1(flow))))
        out = torch.relu(self.conv(torch.cat([cor, flo], dim=1)))
        return torch.cat([out, flow], dim=1)


class FlowHead(nn.Module):
    def __init__(self, inputs: int, hidden: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(inputs, hidden, 3, padding=1)
        self.conv2 = nn.Conv2d(hidden, 2, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv2(torch.relu(self.conv1(x)))


class UpdateBlock(nn.Module):
    """(hidden, context, corr, flow) → (hidden, mask or None, Δflow). The mask (RAFT) is 0.25·mask(hidden)."""

    def __init__(self, small: bool, corr_channels: int) -> None:
        super().__init__()
        self.encoder = MotionEncoder(corr_channels, small)
        if small:
            self.gru: nn.Module = GRUStep(96, 64 + 82, (3, 3))
            self.flow_head = FlowHead(96, 128)
            self.mask = None
        else:
            self.gru = SepConvGRU(128, 128 + 128)
            self.flow_head = FlowHead(128, 256)
            self.mask = nn.Sequential(nn.Conv2d(128, 256, 3, padding=1), nn.ReLU(inplace=True),
                                      nn.Conv2d(256, 64 * 9, 1))

    def forward(self, net: torch.Tensor, inp: torch.Tensor, corr: torch.Tensor, flow: torch.Tensor):
        x = torch.cat([inp, self.encoder(flow, corr)], dim=1)
        net = self.gru(net, x)
        delta = self.flow_head(net)
        mask = None if self.mask is None else 0.25 * self.mask(net)
        return net, mask, delta
