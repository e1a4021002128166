"""netdef deployment pre- and post-processing (docs/teachers_netdef.md, deployment wrapper).

In: RGB uint8 → x/255 − 0.4 → bilinear (antialiased) resize to W' = ceil(W/64)·64, H' = ceil(H/64)·64.
Flow/disparity inputs are resized and their values multiplied by (W'/W, H'/H); occlusion inputs are resized
and re-thresholded at 0.5. Out: resized back to W×H (antialias on), flow ×(W/W', H/H'), disparity ×W/W';
occ/mb/db logits → softmax channel 1 = probability of "occluded"/"boundary".
"""

from __future__ import annotations

import math

import numpy as np
import torch

from distill.teachers.netdef.blocks import resample

DIVISOR = 64  # netdef base_env._deploy_divisor


def model_size(h: int, w: int) -> tuple[int, int]:
    """(H', W'): the next multiples of 64 (KITTI 375×1242 → 384×1280)."""
    return math.ceil(h / DIVISOR) * DIVISOR, math.ceil(w / DIVISOR) * DIVISOR


def images_in(images: np.ndarray, device: torch.device | str) -> torch.Tensor:
    """N×H×W×3 uint8 RGB → N×3×H'×W' float32, x/255 − 0.4, resized."""
    x = torch.from_numpy(np.ascontiguousarray(images)).to(device).permute(0, 3, 1, 2).float() / 255.0 - 0.4
    return resample(x, model_size(*images.shape[1:3]), antialias=True)


def field_in(values: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """A flow (B×2) or disparity (B×1) at H×W in px → H'×W' with values rescaled to the new width/height."""
    h, w = values.shape[-2:]
    out = resample(values, size, antialias=True)
    scale = torch.tensor([size[1] / w, size[0] / h][: values.shape[1]], device=values.device, dtype=values.dtype)
    return out * scale.view(1, -1, 1, 1)


def mask_in(mask: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """A hard 0/1 map B×1×H×W → H'×W', bilinearly resized and thresholded at 0.5."""
    return (resample(mask.float(), size, antialias=True) > 0.5).float()


def field_out(values: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """Model-space flow/disparity (B×2 / B×1 at H'×W') → px at the original H×W."""
    return field_in(values, size)  # the same resize-and-rescale, in the other direction


def soft_out(logits: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """2-channel logits at H'×W' → B×H×W probability of channel 1 (resized linearly, then softmax)."""
    return torch.softmax(resample(logits, size, antialias=True), 1)[:, 1]
