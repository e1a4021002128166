"""Architecture_S: FlowNetS on one C_in-channel tensor (docs/teachers_netdef.md).

exit_after=2: the output is the level-2 prediction (1/4 resolution). exit_after=0: two more refine levels,
refine_1 (skip conv1) and refine_0 (skip ``conv_edges``, a 3×3 conv of the first image to 16 ch at full
resolution), so the output is at full resolution. TF scopes: ``<net>/encoder/...``, ``<net>/decoder/...``.
"""

from __future__ import annotations

import torch
from torch import nn

from distill.teachers.netdef.blocks import Conv, Predict, Refine
from distill.teachers.netdef.flownet_c import Decoder


class EncoderS(nn.Module):
    def __init__(self, cin: int, n: int) -> None:
        super().__init__()
        self.conv1 = Conv(cin, 64, 7, 2)
        self.conv2 = Conv(64, 128, 5, 2)
        self.conv3 = Conv(128, 256, 5, 2)
        self.conv3_1 = Conv(256, 256, 3)
        self.conv4 = Conv(256, 512, 3, 2)
        self.conv4_1 = Conv(512, 512, 3)
        self.conv5 = Conv(512, 512, 3, 2)
        self.conv5_1 = Conv(512, 512, 3)
        self.conv6 = Conv(512, 1024, 3, 2)
        self.conv6_1 = Conv(1024, 1024, 3)
        self.predict = Predict(1024, n)


class DecoderS(Decoder):
    """Decoder of §2.1, plus refine_1 / conv_edges / refine_0 when decoding to full resolution."""

    def __init__(self, n: int, full_res: bool) -> None:
        super().__init__(n)
        if full_res:
            self.refine_1 = Refine(192 + n, 64, 32, n)
            self.conv_edges = Conv(3, 16, 3)
            self.refine_0 = Refine(96 + n, 16, 16, n)


class ArchitectureS(nn.Module):
    """forward(x, edge_image): x B×C_in×H×W, edge_image B×3×H×W (used when exit_after=0) → raw B×N×h×w."""

    def __init__(self, cin: int, n: int, exit_after: int = 2) -> None:
        super().__init__()
        if exit_after not in (0, 2):
            raise ValueError(f"exit_after must be 0 or 2, got {exit_after}")
        self.n, self.exit_after = n, exit_after
        self.encoder = EncoderS(cin, n)
        self.decoder = DecoderS(n, full_res=exit_after == 0)

    def forward(self, x: torch.Tensor, edge_image: torch.Tensor | None = None) -> torch.Tensor:
        e = self.encoder
        c1 = e.conv1(x)
        c2 = e.conv2(c1)
        c3 = e.conv3_1(e.conv3(c2))
        c4 = e.conv4_1(e.conv4(c3))
        c5 = e.conv5_1(e.conv5(c4))
        c6 = e.conv6_1(e.conv6(c5))
        cat, pred = self.decoder(c6, e.predict(c6), [c5, c4, c3, c2])
        if self.exit_after == 0:
            if edge_image is None:
                raise ValueError("exit_after=0 needs the edge image")
            d = self.decoder
            cat, pred = d.refine_1(cat, c1, pred)
            _, pred = d.refine_0(cat, d.conv_edges(edge_image), pred)
        return pred
