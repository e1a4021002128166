"""The all-pairs correlation pyramid and its lookup (fp32).

Level 0 is C[b, y1, x1, y2, x2] = ⟨f1(y1, x1), f2(y2, x2)⟩ / √D over every pair of 1/8-resolution pixels; levels
1..L−1 average-pool the (y2, x2) dims 2×2 (sizes rounded down). A lookup at ``coords`` (B×2×h×w, x then y, in
1/8-resolution px of image 2) samples each level i bilinearly (align_corners, zeros outside) at coords/2^i plus
every offset in [−r, r]², and returns B×L(2r+1)²×h×w: level-major, and within a level channel a(2r+1)+b holds
x offset a−r and y offset b−r (x is the slow index).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F


class CorrPyramid:
    def __init__(self, fmap1: torch.Tensor, fmap2: torch.Tensor, levels: int = 4, radius: int = 4) -> None:
        b, d, h, w = fmap1.shape
        fmap1, fmap2 = fmap1.float(), fmap2.float()
        vol = torch.matmul(fmap1.view(b, d, h * w).transpose(1, 2), fmap2.view(b, d, h * w))
        vol = vol.view(b * h * w, 1, h, w) / torch.sqrt(torch.tensor(d).float())
        self.radius, self.pyramid = radius, [vol]
        for _ in range(levels - 1):
            vol = F.avg_pool2d(vol, 2, stride=2)
            self.pyramid.append(vol)

    def __call__(self, coords: torch.Tensor) -> torch.Tensor:
        r = self.radius
        b, _, h, w = coords.shape
        offsets = torch.linspace(-r, r, 2 * r + 1, device=coords.device)
        # delta[a, b] = (offsets[a], offsets[b]); the first component moves x
        delta = torch.stack(torch.meshgrid(offsets, offsets, indexing="ij"), dim=-1).view(1, 2 * r + 1, 2 * r + 1, 2)
        centre = coords.permute(0, 2, 3, 1).reshape(b * h * w, 1, 1, 2)
        out = []
        for i, vol in enumerate(self.pyramid):
            xy = centre / 2**i + delta
            hi, wi = vol.shape[-2:]
            x, y = xy.split([1, 1], dim=-1)
            grid = torch.cat([2 * x / (wi - 1) - 1, 2 * y / (hi - 1) - 1], dim=-1)
            out.append(F.grid_sample(vol, grid, align_corners=True).view(b, h, w, -1))
        return torch.cat(out, dim=-1).permute(0, 3, 1, 2).contiguous().float()
