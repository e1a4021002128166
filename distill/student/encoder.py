"""The shared 6-level feature pyramid (docs/student.md): one set of weights for L1, R1, L2 and R2."""

from __future__ import annotations

import torch
from torch import nn


def conv(cin: int, cout: int, stride: int = 1, dilation: int = 1, act: bool = True) -> nn.Sequential | nn.Conv2d:
    """3×3 conv with bias, 'same' padding (dilation-aware), optional LeakyReLU(0.1)."""
    layer = nn.Conv2d(cin, cout, 3, stride, padding=dilation, dilation=dilation, bias=True)
    return nn.Sequential(layer, nn.LeakyReLU(0.1, inplace=True)) if act else layer


class Encoder(nn.Module):
    """Six blocks of three 3×3 convs (strides 2, 1, 1), LeakyReLU(0.1) after each.

    forward(x: B×3×H×W in [0, 1]) -> list of 7 entries ``[None, f1, ..., f6]``; f_k is B×channels[k-1]×H/2^k×W/2^k.
    """

    def __init__(self, channels: tuple[int, ...] = (16, 32, 64, 96, 128, 196)) -> None:
        super().__init__()
        blocks, cin = [], 3
        for cout in channels:
            blocks.append(nn.Sequential(conv(cin, cout, 2), conv(cout, cout), conv(cout, cout)))
            cin = cout
        self.blocks = nn.ModuleList(blocks)

    def forward(self, x: torch.Tensor) -> list[torch.Tensor | None]:
        feats: list[torch.Tensor | None] = [None]
        for block in self.blocks:
            x = block(x)
            feats.append(x)
        return feats
