"""Architecture_C: FlowNetC (2-D correlation, 441 ch) / DispNetC (1-D correlation, 81 ch), the first net of a
CSS stack (docs/teachers_netdef.md). Output: the raw N-channel level-2 prediction (1/4 resolution, px).

TF scopes: ``net1/features/conv{1,2,3}`` (Siamese, stored once), ``net1/upper/encoder/...``,
``net1/upper/decoder/refine_{5..2}/...``.
"""

from __future__ import annotations

import torch
from torch import nn

from distill.teachers.netdef.blocks import Conv, Predict, Refine, correlation_1d, correlation_2d


class Features(nn.Module):
    """The shared Siamese tower: conv1 7×7/2 3→64, conv2 5×5/2 →128, conv3 5×5/2 →256."""

    def __init__(self) -> None:
        super().__init__()
        self.conv1 = Conv(3, 64, 7, 2)
        self.conv2 = Conv(64, 128, 5, 2)
        self.conv3 = Conv(128, 256, 5, 2)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        c2 = self.conv2(self.conv1(x))
        return c2, self.conv3(c2)


class EncoderC(nn.Module):
    def __init__(self, corr_channels: int, n: int) -> None:
        super().__init__()
        self.conv_redir = Conv(256, 32, 1)
        self.conv3_1 = Conv(32 + corr_channels, 256, 3)
        self.conv4 = Conv(256, 512, 3, 2)
        self.conv4_1 = Conv(512, 512, 3)
        self.conv5 = Conv(512, 512, 3, 2)
        self.conv5_1 = Conv(512, 512, 3)
        self.conv6 = Conv(512, 1024, 3, 2)
        self.conv6_1 = Conv(1024, 1024, 3)
        self.predict = Predict(1024, n)


class Decoder(nn.Module):
    """refine_5 … refine_2 (widths 512, 256, 128, 64); skips conv5_1, conv4_1, conv3_1, conv2."""

    def __init__(self, n: int, skip2: int = 128) -> None:
        super().__init__()
        self.refine_5 = Refine(1024, 512, 512, n)
        self.refine_4 = Refine(1024 + n, 512, 256, n)
        self.refine_3 = Refine(768 + n, 256, 128, n)
        self.refine_2 = Refine(384 + n, skip2, 64, n)

    def forward(self, c6: torch.Tensor, pred6: torch.Tensor, skips: list[torch.Tensor]) -> tuple[torch.Tensor, ...]:
        x, p = self.refine_5(c6, skips[0], pred6)
        x, p = self.refine_4(x, skips[1], p)
        x, p = self.refine_3(x, skips[2], p)
        return self.refine_2(x, skips[3], p)


class Upper(nn.Module):
    def __init__(self, corr_channels: int, n: int) -> None:
        super().__init__()
        self.encoder = EncoderC(corr_channels, n)
        self.decoder = Decoder(n)


class ArchitectureC(nn.Module):
    """FlowNetC (``corr="2d"``) or DispNetC (``corr="1d"``) with N prediction channels.

    forward(img0, img1): B×3×H×W each (netdef-normalised, H, W multiples of 64) → B×N×H/4×W/4 raw prediction.
    """

    def __init__(self, n: int, corr: str = "2d") -> None:
        super().__init__()
        if corr not in ("1d", "2d"):
            raise ValueError(f"corr must be '1d' or '2d', got {corr!r}")
        self.corr = corr
        self.n = n
        self.features = Features()
        self.upper = Upper(81 if corr == "1d" else 441, n)

    def forward(self, img0: torch.Tensor, img1: torch.Tensor) -> torch.Tensor:
        b = img0.shape[0]
        c2, c3 = self.features(torch.cat([img0, img1], 0))  # Siamese: one pass over both images
        c2a, c3a, c3b = c2[:b], c3[:b], c3[b:]
        corr = correlation_1d(c3a, c3b) if self.corr == "1d" else correlation_2d(c3a, c3b)
        e = self.upper.encoder
        c3_1 = e.conv3_1(torch.cat([e.conv_redir(c3a), corr], 1))
        c4 = e.conv4_1(e.conv4(c3_1))
        c5 = e.conv5_1(e.conv5(c4))
        c6 = e.conv6_1(e.conv6(c5))
        _, pred = self.upper.decoder(c6, e.predict(c6), [c5, c4, c3_1, c2a])
        return pred
