"""The level-2 refinement ("context") nets (docs/student.md): dilated convs on one head's ζ -> a residual."""

from __future__ import annotations

import torch
from torch import nn

from students.dwarf.encoder import conv


class ContextNet(nn.Module):
    """forward(zeta: B×cin×h×w) -> residual B×cout×h×w (linear last conv)."""

    def __init__(self, cin: int, cout: int, widths: tuple[int, ...], dilations: tuple[int, ...]) -> None:
        super().__init__()
        if len(widths) != len(dilations):
            raise ValueError(f"refine widths {widths} and dilations {dilations} differ in length")
        layers = []
        for w, d in zip(widths, dilations, strict=True):
            layers.append(conv(cin, w, dilation=d))
            cin = w
        layers.append(conv(cin, cout, act=False))
        self.net = nn.Sequential(*layers)

    def forward(self, zeta: torch.Tensor) -> torch.Tensor:
        return self.net(zeta)

    @property
    def first(self) -> nn.Conv2d:
        """The conv that reads ζ (the estimator can fuse it, see students.dwarf.fused)."""
        return self.net[0][0]

    def forward_from_first(self, pre: torch.Tensor) -> torch.Tensor:
        """The net given ``first(zeta)`` (pre-activation, bias included)."""
        return self.net[1:](nn.functional.leaky_relu(pre, 0.1))
