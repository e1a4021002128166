"""Sensor noise from a pool: Gaussian rows drawn once per sequence, picked per view at random offsets.

Drawing 1242×375×3 normals per view costs ~18 ms with numpy (~6 ms with cv2.randn); picking rows of a
pool is one copy. Every output row is a random (pool row, column offset) pair, so two views share a row
of noise only by chance and never with a coherent 2D shift: block matchers see white noise.
"""

from __future__ import annotations

import cv2
import numpy as np

POOL_ROWS = 2  # pool height in image heights
POOL_PAD = 4  # extra columns in units of W/16 (column offsets 0 … W/4)


class NoisePool:
    """Gaussian noise N(0, sigma²) DN for H×W×3 images; ``add(image, rng)`` adds it and rounds to uint8."""

    def __init__(self, rng: np.random.Generator, height: int, width: int, sigma: float) -> None:
        self.height, self.width, self.sigma = height, width, float(sigma)
        self.pad = max(1, POOL_PAD * width // 16)
        rows, cols = POOL_ROWS * height, (width + self.pad) * 3
        pool = np.empty((rows, cols), np.float32)
        # OpenCV's RNG is per thread: seeding it here from rng makes the pool a function of rng alone
        cv2.setRNGSeed(int(rng.integers(2**31)))
        cv2.randn(pool, 0.0, self.sigma)
        self.flat = pool.ravel()
        self.row_len = cols

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        """H×W×3 float32 noise: H random pool rows, each from a random column offset."""
        H, W = self.height, self.width
        rows = rng.choice(POOL_ROWS * H, size=H, replace=False)
        offs = rng.integers(0, self.pad + 1, size=H)
        win = np.lib.stride_tricks.sliding_window_view(self.flat, W * 3)
        return win[rows * self.row_len + offs * 3].reshape(H, W, 3)

    def add(self, image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """``image`` (H×W×3 float32 DN) + noise, rounded and saturated to uint8."""
        return cv2.add(image, self.sample(rng), dtype=cv2.CV_8U)
