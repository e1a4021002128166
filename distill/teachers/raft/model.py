"""RAFT / RAFT-small: encoders, the correlation pyramid and the recurrent update loop at 1/8 resolution.

``RAFT(small)(image1, image2, iters)`` takes float B×3×H×W RGB in 0..255 (H, W multiples of 8, at least 128 so that
the coarsest correlation level is 2 px or more), normalises them to 2·(x/255) − 1 and returns (flow at 1/8 in 1/8 px,
flow at full resolution in px) after ``iters`` updates. Channel 0 is u (+x right), channel 1 v (+y down): image 1
pixel → its match in image 2. RAFT upsamples convexly (a softmax over the 3×3 neighbourhood, 8×8 sub-pixels, from the
mask head); RAFT-small bilinearly (align_corners), both ×8 in value. ``pad``/``unpad`` replicate-pad to a multiple
of 8 and crop back: ``kitti`` mode pads the bottom only in height, ``sintel`` splits it; both split the width
floor/ceil (left gets the smaller half).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from distill.teachers.raft.corr import CorrPyramid
from distill.teachers.raft.encoders import Encoder
from distill.teachers.raft.update import UpdateBlock

MIN_SIZE = 128  # padded H and W: below it the coarsest correlation level is 1 px wide and the lookup divides by 0


@dataclass(frozen=True)
class Arch:
    small: bool
    hidden: int
    context: int
    levels: int
    radius: int
    feature_dim: int


ARCHS = {"raft": Arch(False, 128, 128, 4, 4, 256), "raft-small": Arch(True, 96, 64, 4, 3, 128)}


def coords_grid(b: int, h: int, w: int, device: torch.device) -> torch.Tensor:
    """B×2×h×w pixel positions, channel 0 x, channel 1 y."""
    ys, xs = torch.meshgrid(torch.arange(h, device=device), torch.arange(w, device=device), indexing="ij")
    return torch.stack([xs, ys], dim=0).float()[None].repeat(b, 1, 1, 1)


def convex_upsample(flow: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """B×2×h×w flow (1/8 px) and B×576×h×w mask logits → B×2×8h×8w flow in px."""
    b, _, h, w = flow.shape
    weights = torch.softmax(mask.view(b, 1, 9, 8, 8, h, w), dim=2)
    patches = F.unfold(8 * flow, [3, 3], padding=1).view(b, 2, 9, 1, 1, h, w)
    up = torch.sum(weights * patches, dim=2).permute(0, 1, 4, 2, 5, 3)
    return up.reshape(b, 2, 8 * h, 8 * w)


def bilinear_upsample(flow: torch.Tensor) -> torch.Tensor:
    return 8 * F.interpolate(flow, size=(8 * flow.shape[2], 8 * flow.shape[3]), mode="bilinear", align_corners=True)


class RAFT(nn.Module):
    def __init__(self, name: str = "raft") -> None:
        super().__init__()
        self.arch = a = ARCHS[name]
        self.fnet = Encoder(a.feature_dim, "instance", a.small)
        self.cnet = Encoder(a.hidden + a.context, "none" if a.small else "batch", a.small)
        self.update_block = UpdateBlock(a.small, a.levels * (2 * a.radius + 1) ** 2)

    def forward(self, image1: torch.Tensor, image2: torch.Tensor, iters: int = 12,
                flow_init: torch.Tensor | None = None, autocast_dtype: torch.dtype | None = None):
        a = self.arch
        image1 = (2 * (image1 / 255.0) - 1.0).contiguous()
        image2 = (2 * (image2 / 255.0) - 1.0).contiguous()
        mixed = (torch.autocast(image1.device.type, dtype=autocast_dtype) if autocast_dtype is not None
                 else contextlib.nullcontext())
        with mixed:
            fmap1, fmap2 = self.fnet(torch.cat([image1, image2], dim=0)).chunk(2, dim=0)
        corr = CorrPyramid(fmap1.float(), fmap2.float(), a.levels, a.radius)
        with mixed:
            net, inp = torch.split(self.cnet(image1), [a.hidden, a.context], dim=1)
            net, inp = torch.tanh(net), torch.relu(inp)
        b, _, h, w = image1.shape
        coords0 = coords_grid(b, h // 8, w // 8, image1.device)
        coords1 = coords_grid(b, h // 8, w // 8, image1.device)
        if flow_init is not None:
            coords1 = coords1 + flow_init
        mask = None
        for _ in range(iters):
            coords1 = coords1.detach()
            feats = corr(coords1)
            with mixed:
                net, mask, delta = self.update_block(net, inp, feats, coords1 - coords0)
            coords1 = coords1 + delta
        low = coords1 - coords0
        up = bilinear_upsample(low) if mask is None else convex_upsample(low, mask)
        return low, up


def padding(h: int, w: int, mode: str = "kitti") -> tuple[int, int, int, int]:
    """(left, right, top, bottom) replicate padding to multiples of 8."""
    ph, pw = -h % 8, -w % 8
    if mode == "sintel":
        return pw // 2, pw - pw // 2, ph // 2, ph - ph // 2
    if mode == "kitti":
        return pw // 2, pw - pw // 2, 0, ph
    raise ValueError(f"unknown padding mode {mode!r}; use kitti or sintel")


def pad(x: torch.Tensor, pads: tuple[int, int, int, int]) -> torch.Tensor:
    return F.pad(x, list(pads), mode="replicate")


def unpad(x: torch.Tensor, pads: tuple[int, int, int, int]) -> torch.Tensor:
    left, right, top, bottom = pads
    h, w = x.shape[-2:]
    return x[..., top : h - bottom, left : w - right]
