"""RAFT-Stereo (Lipson, Teed & Deng, 3DV 2021): the princeton-vl/RAFT-Stereo architecture at 1/2^K.

``RAFTStereo(name)(left, right, iters)`` takes float B×3×H×W RGB in 0..255 of a rectified pair (H, W multiples of
32 — :func:`stereo_padding` — and W at least :func:`min_width`), normalises them to 2·(x/255) − 1 and returns
(flow at 1/2^K in 1/2^K px, B×2×h×w; x-flow at full resolution in px, B×1×H×W) after ``iters`` updates. The flow is
left pixel → its match in the right image along the row, so it is **the negative disparity**; the vertical update is
zeroed at every step.

- Features: ``fnet`` (the RAFT encoder, instance norm, 256 channels at 1/2^K) on both images, or with
  ``shared_backbone`` the context trunk run on [left; right] and ``conv2`` (a residual block, instance norm, and a
  3×3 conv to 256) on its 1/2^K output.
- Context (left image only): ``cnet``, the same trunk plus two more stride-2 stages (``layer4``, ``layer5``) with a
  hidden head and a context head per level (``outputs08``/``outputs16``: residual block + 3×3 conv; ``outputs32``:
  3×3 conv); hidden = tanh, context = relu, and ``context_zqr_convs[l]`` turns it into the GRU's (cz, cr, cq) once.
- Updates: :class:`~distill.teachers.raft.stereo_update.MultiUpdateBlock` on the
  :class:`~distill.teachers.raft.stereo_corr.RowCorrPyramid` lookups; with ``slow_fast`` the coarser GRUs take extra
  steps before each full update. Convex upsampling by 2^K (a softmax over the 3×3 neighbourhood per sub-pixel).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from distill.teachers.raft.encoders import Encoder, ResidualBlock, make_norm, strides
from distill.teachers.raft.model import coords_grid
from distill.teachers.raft.stereo_corr import RowCorrPyramid
from distill.teachers.raft.stereo_update import HIDDEN, MultiUpdateBlock, pool2x

DIVISOR = 32  # upstream pads every input to a multiple of 32 (its evaluation's InputPadder)


@dataclass(frozen=True)
class StereoArch:
    shared_backbone: bool
    downsample: int  # K: the update grid is at 1/2^K
    gru_levels: int
    slow_fast: bool
    context_norm: str = "batch"
    levels: int = 4
    radius: int = 4
    default_iters: int = 32


STEREO_ARCHS = {
    "raft-stereo": StereoArch(False, 2, 3, False),
    # the realtime checkpoint's README flags; upstream's evaluation of it uses 7 iterations
    "raft-stereo-realtime": StereoArch(True, 3, 2, True, default_iters=7),
}


def min_width(name: str) -> int:
    """The smallest padded width: the coarsest correlation level (1/2^(K+levels−1)) must be 2 px wide."""
    a = STEREO_ARCHS[name]
    return 2 ** (a.downsample + a.levels)


def _stage(cin: int, cout: int, norm: str, stride: int) -> nn.Sequential:
    return nn.Sequential(ResidualBlock(cin, cout, norm, stride), ResidualBlock(cout, cout, norm, 1))


class ContextEncoder(nn.Module):
    """conv1 7×7 → norm1 → relu → layer1..3 (64, 96, 128) at 1/2^K → layer4, layer5 (stride 2); two heads per level
    (j = 0 hidden, 1 context). ``forward`` returns the heads of the first ``gru_levels`` levels and the trunk."""

    def __init__(self, norm: str, downsample: int) -> None:
        super().__init__()
        stem, s1, s2, s3 = strides(downsample)
        self.conv1 = nn.Conv2d(3, 64, 7, stride=stem, padding=3)
        self.norm1 = make_norm(norm, 64)
        self.layer1, self.layer2, self.layer3 = _stage(64, 64, norm, s1), _stage(64, 96, norm, s2), \
            _stage(96, 128, norm, s3)
        self.layer4, self.layer5 = _stage(128, 128, norm, 2), _stage(128, 128, norm, 2)

        def head() -> nn.Sequential:
            return nn.Sequential(ResidualBlock(128, 128, norm, 1), nn.Conv2d(128, HIDDEN, 3, padding=1))

        self.outputs08 = nn.ModuleList([head(), head()])
        self.outputs16 = nn.ModuleList([head(), head()])
        self.outputs32 = nn.ModuleList([nn.Conv2d(128, HIDDEN, 3, padding=1) for _ in range(2)])

    def trunk(self, x: torch.Tensor) -> torch.Tensor:
        x = torch.relu(self.norm1(self.conv1(x)))
        return self.layer3(self.layer2(self.layer1(x)))

    def heads(self, x: torch.Tensor, gru_levels: int) -> list[list[torch.Tensor]]:
        out = [[f(x) for f in self.outputs08]]
        if gru_levels > 1:
            x = self.layer4(x)
            out.append([f(x) for f in self.outputs16])
        if gru_levels > 2:
            x = self.layer5(x)
            out.append([f(x) for f in self.outputs32])
        return out


def convex_upsample(flow: torch.Tensor, mask: torch.Tensor, factor: int) -> torch.Tensor:
    """B×C×h×w flow (grid px) and B×9f²×h×w mask logits → B×C×fh×fw flow in px (f = ``factor``)."""
    b, c, h, w = flow.shape
    weights = torch.softmax(mask.view(b, 1, 9, factor, factor, h, w), dim=2)
    patches = F.unfold(factor * flow, [3, 3], padding=1).view(b, c, 9, 1, 1, h, w)
    up = torch.sum(weights * patches, dim=2).permute(0, 1, 4, 2, 5, 3)
    return up.reshape(b, c, factor * h, factor * w)


class RAFTStereo(nn.Module):
    def __init__(self, name: str = "raft-stereo") -> None:
        super().__init__()
        self.arch = a = STEREO_ARCHS[name]
        self.cnet = ContextEncoder(a.context_norm, a.downsample)
        self.update_block = MultiUpdateBlock(a.gru_levels, a.levels * (2 * a.radius + 1), 2**a.downsample)
        self.context_zqr_convs = nn.ModuleList([nn.Conv2d(HIDDEN, 3 * HIDDEN, 3, padding=1)
                                                for _ in range(a.gru_levels)])
        if a.shared_backbone:
            self.conv2 = nn.Sequential(ResidualBlock(128, 128, "instance", 1), nn.Conv2d(128, 256, 3, padding=1))
        else:
            self.fnet = Encoder(256, "instance", small=False, downsample=a.downsample)

    def forward(self, left: torch.Tensor, right: torch.Tensor, iters: int = 32,
                autocast_dtype: torch.dtype | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        a = self.arch
        left = (2 * (left / 255.0) - 1.0).contiguous()
        right = (2 * (right / 255.0) - 1.0).contiguous()
        mixed = (torch.autocast(left.device.type, dtype=autocast_dtype) if autocast_dtype is not None
                 else contextlib.nullcontext())
        with mixed:
            if a.shared_backbone:
                both = self.cnet.trunk(torch.cat([left, right], dim=0))
                heads = self.cnet.heads(both[: left.shape[0]], a.gru_levels)
                fmap1, fmap2 = self.conv2(both).chunk(2, dim=0)
            else:
                heads = self.cnet.heads(self.cnet.trunk(left), a.gru_levels)
                fmap1, fmap2 = self.fnet(torch.cat([left, right], dim=0)).chunk(2, dim=0)
            net = [torch.tanh(h) for h, _ in heads]
            ctx = [list(conv(torch.relu(c)).split(HIDDEN, dim=1))
                   for (_, c), conv in zip(heads, self.context_zqr_convs, strict=True)]
        corr = RowCorrPyramid(fmap1.float(), fmap2.float(), a.levels, a.radius)
        b, _, h, w = net[0].shape
        coords0 = coords_grid(b, h, w, left.device)
        coords1 = coords0.clone()
        mask = None
        for _ in range(iters):
            coords1 = coords1.detach()
            feats = corr(coords1)
            with mixed:
                if a.slow_fast and a.gru_levels == 3:
                    net[2] = self.update_block.gru32(net[2], ctx[2], pool2x(net[1]))
                if a.slow_fast and a.gru_levels > 1:
                    net = self.update_block.coarse(net, ctx, with32=a.gru_levels == 3)
                net, mask, delta = self.update_block(net, ctx, feats, coords1 - coords0)
            delta = delta.float()
            delta[:, 1] = 0.0  # the epipolar constraint: rectified matches lie on the same row
            coords1 = coords1 + delta
        low = coords1 - coords0
        up = convex_upsample(low, mask.float(), 2**a.downsample)[:, :1]
        return low, up


def stereo_padding(h: int, w: int) -> tuple[int, int, int, int]:
    """(left, right, top, bottom) replicate padding to multiples of 32, split floor/ceil on each axis (upstream's
    ``InputPadder(divis_by=32)``, sintel mode): 375×1242 → 384×1248 with (3, 3, 4, 5)."""
    ph, pw = -h % DIVISOR, -w % DIVISOR
    return pw // 2, pw - pw // 2, ph // 2, ph - ph // 2
