"""The level-2 context network (docs/student.md): per head, dilated 3×3 convs on its ζ -> a residual estimate."""

from __future__ import annotations

import torch
from torch import nn

from distill.student.encoder import conv
from distill.student.estimator import HEADS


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


def context_nets(zeta_channels: int, widths: tuple[int, ...], dilations: tuple[int, ...]) -> nn.ModuleDict:
    """One ContextNet per head (d1, d12, flow), each from that head's ζ to its 1, 1 or 2 residual channels."""
    return nn.ModuleDict({name: ContextNet(zeta_channels, n, widths, dilations) for name, n in HEADS})


def context_residual(nets: nn.ModuleDict, zetas: dict[str, torch.Tensor]) -> torch.Tensor:
    """B×4×h×w [ΔD1, ΔD2, Δu, Δv]: each head's context net on that head's ζ."""
    return torch.cat([nets[name](zetas[name]) for name, _ in HEADS], 1)
