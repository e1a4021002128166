"""The correlation's literal definition as a float64 pixel loop: the oracle of every implementation's test."""

from __future__ import annotations

import torch


def reference_correlation(a: torch.Tensor, b: torch.Tensor, rx: int, ry: int) -> torch.Tensor:
    """out[(dy+ry)(2rx+1)+dx+rx, y, x] = mean_c a[c,y,x] b[c,y+dy,x+dx], 0 outside: B×K×H×W float64."""
    n, c, h, w = a.shape
    out = torch.zeros(n, (2 * rx + 1) * (2 * ry + 1), h, w, dtype=torch.float64)
    for k, (dy, dx) in enumerate((dy, dx) for dy in range(-ry, ry + 1) for dx in range(-rx, rx + 1)):
        for y in range(h):
            for x in range(w):
                if 0 <= y + dy < h and 0 <= x + dx < w:
                    out[:, k, y, x] = (a[:, :, y, x] * b[:, :, y + dy, x + dx]).mean(1)
    return out
