"""A tiny in-memory scene for trainer tests: a random texture seen with a known disparity and flow."""

from __future__ import annotations

import numpy as np

from distill.labels.schema import Labels


def _shift(img: np.ndarray, dx: float, dy: float) -> np.ndarray:
    import cv2

    m = np.float32([[1, 0, dx], [0, 1, dy]])
    return cv2.warpAffine(img, m, (img.shape[1], img.shape[0]), borderMode=cv2.BORDER_REFLECT)


class WarpedTexture:
    """Sample i: L1 a smooth random texture; R1 = L1 shifted left by d; L2 = L1 moved by (u, v); R2 = L2 by d2."""

    def __init__(self, n: int, h: int = 64, w: int = 128, seed: int = 0) -> None:
        self.n, self.h, self.w, self.seed = n, h, w, seed

    def __len__(self) -> int:
        return self.n

    def name(self, i: int) -> str:
        return f"fake/{i}"

    def params(self, i: int) -> tuple[float, float, float, float]:
        r = np.random.default_rng([self.seed, i])
        return float(r.uniform(2, 6)), float(r.uniform(2, 6)), float(r.uniform(-3, 3)), float(r.uniform(-2, 2))

    def load(self, i: int):
        import cv2

        r = np.random.default_rng([self.seed, i, 1])
        small = r.integers(0, 255, (self.h // 4, self.w // 4, 3)).astype(np.uint8)
        l1 = cv2.resize(small, (self.w, self.h), interpolation=cv2.INTER_CUBIC)
        d1, d2, u, v = self.params(i)
        l2 = _shift(l1, u, v)
        imgs = {"l1": l1, "r1": _shift(l1, -d1, 0), "l2": l2, "r2": _shift(l2, -d2, 0)}
        shape = (self.h, self.w)
        m = np.ones(shape, bool)
        flow = np.dstack([np.full(shape, u, np.float32), np.full(shape, v, np.float32)])
        return imgs, Labels(d1=np.full(shape, d1, np.float32), d2=np.full(shape, d2, np.float32), flow=flow,
                            valid={"d1": m, "d2": m, "flow": m})
