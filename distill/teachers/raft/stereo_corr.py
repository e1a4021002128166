"""RAFT-Stereo's 1-D correlation pyramid (``reg``: the whole volume, fp32) and its lookup along the rows.

Level 0 is C[b, y, x1, x2] = ⟨f1(y, x1), f2(y, x2)⟩ / √D for every pair of pixels of one row of the rectified
feature maps (D channels, at 1/2^K); level i averages level i−1 over x2 pairs (width halved, rounded down). A lookup
at ``coords`` (B×2×h×w; only channel 0, x in feature px of the right view, is read) samples each level i linearly at
x/2^i + every offset in [−r, r] (align_corners, 0 outside the row) and returns B×L(2r+1)×h×w, level-major, offset
−r first. The coarsest level must be at least 2 px wide: the normalised grid divides by its width − 1.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


class RowCorrPyramid:
    def __init__(self, fmap1: torch.Tensor, fmap2: torch.Tensor, levels: int = 4, radius: int = 4) -> None:
        b, d, h, w = fmap1.shape
        fmap1, fmap2 = fmap1.float(), fmap2.float()
        # (b, h, w1, d) @ (b, h, d, w2): one matrix product per row
        vol = torch.matmul(fmap1.permute(0, 2, 3, 1), fmap2.permute(0, 2, 1, 3)) / torch.sqrt(torch.tensor(d).float())
        vol = vol.reshape(b * h * w, 1, 1, w)
        self.radius, self.pyramid = radius, [vol]
        for _ in range(levels - 1):
            vol = F.avg_pool2d(vol, [1, 2], stride=[1, 2])
            self.pyramid.append(vol)

    def __call__(self, coords: torch.Tensor) -> torch.Tensor:
        r = self.radius
        b, _, h, w = coords.shape
        offsets = torch.linspace(-r, r, 2 * r + 1, device=coords.device).view(1, 1, 2 * r + 1, 1)
        x = coords[:, :1].permute(0, 2, 3, 1).reshape(b * h * w, 1, 1, 1)
        out = []
        for i, vol in enumerate(self.pyramid):
            xi = x / 2**i + offsets
            # a 1-px-high volume: y = 0 samples its only row (align_corners maps −1 and 1 both to it)
            grid = torch.cat([2 * xi / (vol.shape[-1] - 1) - 1, torch.zeros_like(xi)], dim=-1)
            out.append(F.grid_sample(vol, grid, align_corners=True).view(b, h, w, -1))
        return torch.cat(out, dim=-1).permute(0, 3, 1, 2).contiguous().float()
