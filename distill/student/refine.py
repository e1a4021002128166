"""The level-2 context network (docs/student.md): per head, dilated 3×3 convs on its ζ -> a residual estimate."""

from __future__ import annotations

import torch
from torch import nn

from distill.student.encoder import conv
from distill.student.estimator import HEADS


class DilatedConv2d(nn.Conv2d):
    """nn.Conv2d (same parameters, same state_dict keys) that runs in fp32 even under autocast. oneDNN's bf16
    backward of dilated convs on channels_last inputs kills the process (SIGSEGV with torch 2.13 and 2.14.1 on an
    AMD EPYC with avx512_bf16: tiny's 24→16 channels at dilations 4-16 on level-2 maps of 40×100 and larger,
    i.e. training crops from 448×160 up; benchmarks/dilated_bf16_repro.py). NCHW or fp32 runs; the context
    nets' dilated convs are a small share of the FLOPs."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if torch.is_autocast_enabled(x.device.type):
            with torch.autocast(x.device.type, enabled=False):
                return super().forward(x.float())
        return super().forward(x)


def _layer(cin: int, cout: int, dilation: int) -> nn.Sequential:
    """3×3 conv with bias, 'same' padding, LeakyReLU(0.1): encoder.conv's layer, dilated ones in fp32."""
    if dilation == 1:
        return conv(cin, cout)
    return nn.Sequential(DilatedConv2d(cin, cout, 3, 1, padding=dilation, dilation=dilation, bias=True),
                         nn.LeakyReLU(0.1, inplace=True))


class ContextNet(nn.Module):
    """forward(zeta: B×cin×h×w) -> residual B×cout×h×w (linear last conv)."""

    def __init__(self, cin: int, cout: int, widths: tuple[int, ...], dilations: tuple[int, ...]) -> None:
        super().__init__()
        if len(widths) != len(dilations):
            raise ValueError(f"refine widths {widths} and dilations {dilations} differ in length")
        layers = []
        for w, d in zip(widths, dilations, strict=True):
            layers.append(_layer(cin, w, d))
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
