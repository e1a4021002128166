"""The feature and context encoders: a 7×7 stride-2 stem and three stages of two residual blocks, output at 1/8.

RAFT uses residual blocks (two 3×3 convs) with widths 64/96/128; RAFT-small uses bottleneck blocks (1×1, 3×3, 1×1)
with widths 32/64/96. The second and third stages start with a stride-2 block whose shortcut is a 1×1 stride-2 conv
followed by the block's norm (``downsample.0``, ``downsample.1``); so does any block that changes the width (a 1×1
stride-1 conv: RAFT-Stereo's second stage at 1/4 resolution). Norms: ``instance`` (no parameters), ``batch``
(eval-mode BatchNorm) or ``none`` (identity).
"""

from __future__ import annotations

import torch
from torch import nn


def make_norm(kind: str, channels: int) -> nn.Module:
    if kind == "instance":
        return nn.InstanceNorm2d(channels)
    if kind == "batch":
        return nn.BatchNorm2d(channels)
    if kind == "none":
        return nn.Sequential()
    raise ValueError(f"unknown norm {kind!r}; use instance, batch or none")


def _shortcut(cin: int, cout: int, stride: int, norm: str) -> nn.Sequential | None:
    if stride == 1 and cin == cout:
        return None
    return nn.Sequential(nn.Conv2d(cin, cout, 1, stride=stride), make_norm(norm, cout))


class ResidualBlock(nn.Module):
    """relu(shortcut(x) + relu(n2(conv2(relu(n1(conv1(x))))))); conv1 carries the stride."""

    def __init__(self, cin: int, cout: int, norm: str, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, padding=1, stride=stride)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1)
        self.norm1, self.norm2 = make_norm(norm, cout), make_norm(norm, cout)
        self.downsample = _shortcut(cin, cout, stride, norm)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = torch.relu(self.norm1(self.conv1(x)))
        y = torch.relu(self.norm2(self.conv2(y)))
        if self.downsample is not None:
            x = self.downsample(x)
        return torch.relu(x + y)


class BottleneckBlock(nn.Module):
    """1×1 cin→c/4, 3×3 c/4→c/4 (with the stride), 1×1 c/4→c, each normed and rectified, plus the shortcut."""

    def __init__(self, cin: int, cout: int, norm: str, stride: int = 1) -> None:
        super().__init__()
        mid = cout // 4
        self.conv1 = nn.Conv2d(cin, mid, 1)
        self.conv2 = nn.Conv2d(mid, mid, 3, padding=1, stride=stride)
        self.conv3 = nn.Conv2d(mid, cout, 1)
        self.norm1, self.norm2, self.norm3 = make_norm(norm, mid), make_norm(norm, mid), make_norm(norm, cout)
        self.downsample = _shortcut(cin, cout, stride, norm)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = torch.relu(self.norm1(self.conv1(x)))
        y = torch.relu(self.norm2(self.conv2(y)))
        y = torch.relu(self.norm3(self.conv3(y)))
        if self.downsample is not None:
            x = self.downsample(x)
        return torch.relu(x + y)


def strides(downsample: int) -> tuple[int, int, int, int]:
    """Strides of conv1, layer1, layer2, layer3 for output at 1/2^downsample (3: RAFT's 1/8; RAFT-Stereo 2 or 3)."""
    return 1 + (downsample > 2), 1, 1 + (downsample > 1), 1 + (downsample > 0)


class Encoder(nn.Module):
    """conv1 7×7 → norm1 → relu → layer1..3 (widths[1:]) → conv2 1×1 → ``out`` channels, at 1/2^``downsample``
    (:func:`strides`; RAFT's 3 gives strides 2, 1, 2, 2)."""

    def __init__(self, out: int, norm: str, small: bool, downsample: int = 3) -> None:
        super().__init__()
        block = BottleneckBlock if small else ResidualBlock
        widths = (32, 32, 64, 96) if small else (64, 64, 96, 128)
        stem, *stage_strides = strides(downsample)
        self.conv1 = nn.Conv2d(3, widths[0], 7, stride=stem, padding=3)
        self.norm1 = make_norm(norm, widths[0])
        stages, cin = [], widths[0]
        for width, stride in zip(widths[1:], stage_strides, strict=True):
            stages.append(nn.Sequential(block(cin, width, norm, stride), block(width, width, norm, 1)))
            cin = width
        self.layer1, self.layer2, self.layer3 = stages
        self.conv2 = nn.Conv2d(cin, out, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = torch.relu(self.norm1(self.conv1(x)))
        return self.conv2(self.layer3(self.layer2(self.layer1(x))))
