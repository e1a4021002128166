"""Feature warping (docs/student.md, forward pass): horizontal sampler for R1, replicate-border backward warp
for L2 / R2.

All displacements are in pixels of the level being warped, DWARF's signs (disparities negative: R1 is sampled at
x + d with d < 0).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


def _base_grid(h: int, w: int, like: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    ys = torch.arange(h, device=like.device, dtype=like.dtype).view(1, h, 1)
    xs = torch.arange(w, device=like.device, dtype=like.dtype).view(1, 1, w)
    return xs, ys


def _sample(feat: torch.Tensor, x: torch.Tensor, y: torch.Tensor, padding: str) -> torch.Tensor:
    """Bilinear sample ``feat`` (B×C×H×W) at pixel coordinates x, y (B×H×W), align_corners=True mapping."""
    h, w = feat.shape[-2:]
    gx = x * (2.0 / max(w - 1, 1)) - 1.0
    gy = y * (2.0 / max(h - 1, 1)) - 1.0
    grid = torch.stack((gx, gy), -1)
    out = F.grid_sample(feat, grid, mode="bilinear", padding_mode=padding, align_corners=True)
    if feat.dim() == 4 and not feat.is_contiguous() and feat.is_contiguous(memory_format=torch.channels_last):
        # grid_sample returns NCHW; the model runs channels_last (distill.student.model), keep it so
        out = out.contiguous(memory_format=torch.channels_last)
    return out


def warp_horizontal(feat: torch.Tensor, disp: torch.Tensor) -> torch.Tensor:
    """Sample feat (B×C×H×W) at (x + disp, y), disp B×1×H×W; out of range -> 0.

    Reproduces the quirk of the official 1D sampler: the last row and every sample at x + disp >= W − 1 get zero
    weight, so those outputs are 0.
    """
    h, w = feat.shape[-2:]
    xs, ys = _base_grid(h, w, feat)
    x = xs + disp[:, 0]
    out = _sample(feat, x, ys.expand_as(x), "zeros")
    keep = (x < w - 1) & (ys < h - 1)
    return out * keep.unsqueeze(1).to(out.dtype)


def warp_backward(feat: torch.Tensor, flow: torch.Tensor) -> torch.Tensor:
    """Backward warp: sample feat at (x + u, y + v) with clamped (border-replicate) coordinates; flow B×2×H×W."""
    h, w = feat.shape[-2:]
    xs, ys = _base_grid(h, w, feat)
    return _sample(feat, xs + flow[:, 0], ys + flow[:, 1], "border")
