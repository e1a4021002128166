"""Backward warping on the CPU (numpy + cv2.remap), the same operation as lmbspecialops' flow warp.

out(x, y) = bilinear sample of ``values`` at (x + u, y + v); samples that leave the frame are 0 and
flagged outside (netdef's flow warp; docs/teachers_netdef.md).
"""

from __future__ import annotations

import cv2
import numpy as np


def _maps(flow: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    h, w = flow.shape[:2]
    gx, gy = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))
    mx = gx + flow[..., 0]
    my = gy + flow[..., 1]
    inside = (mx >= 0) & (mx <= w - 1) & (my >= 0) & (my <= h - 1)
    return mx, my, inside


def backward_warp(
    values: np.ndarray, flow: np.ndarray, valid: np.ndarray | None = None, min_weight: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """Sample ``values`` (H×W or H×W×C float32) at x + flow (H×W×2 px).

    With ``valid`` (H×W bool on the source grid), only valid source pixels contribute: the bilinear
    weights of the valid taps are renormalised, and a target pixel is kept when their sum ≥ ``min_weight``.
    Returns (warped values, H×W bool ok = inside the frame [and enough valid weight]); not-ok pixels are 0.
    """
    mx, my, ok = _maps(flow)
    src = np.ascontiguousarray(values, dtype=np.float32)

    def remap(a: np.ndarray) -> np.ndarray:
        return cv2.remap(a, mx, my, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    if valid is None:
        out = remap(src)
    else:
        wgt = remap(valid.astype(np.float32))
        masked = src * (valid[..., None] if src.ndim == 3 else valid)
        num = remap(np.ascontiguousarray(masked, dtype=np.float32))
        ok &= wgt >= min_weight
        safe = np.where(ok, wgt, 1.0)
        out = num / (safe[..., None] if src.ndim == 3 else safe)
    if out.ndim == 2 and src.ndim == 3:  # cv2 drops a trailing channel axis of size 1
        out = out[..., None]
    out = np.where(ok[..., None] if out.ndim == 3 else ok, out, 0.0).astype(np.float32)
    return out, ok
