"""Resampling for a prediction at another size: the input images to the network's size, its outputs back.

Images: AREA (cv2.INTER_AREA) when shrinking, bilinear (cv2.INTER_LINEAR) when enlarging. Outputs: bilinear
(cv2.INTER_LINEAR, pixel centres aligned), then the values scaled to the input's px: disparities and u by the
width ratio W_in / W_net, v by the height ratio H_in / H_net.
"""

from __future__ import annotations

import numpy as np


def resize_image(image: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """H×W×3 uint8 → size (W, H) px, H×W×3 uint8: AREA when shrinking (either side), bilinear otherwise; the
    image itself when it is that size already."""
    import cv2

    h, w = image.shape[:2]
    if (w, h) == tuple(size):
        return image
    shrink = size[0] < w or size[1] < h
    return cv2.resize(image, tuple(size), interpolation=cv2.INTER_AREA if shrink else cv2.INTER_LINEAR)


def _resize_map(x: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    import cv2

    return cv2.resize(np.ascontiguousarray(x, dtype=np.float32), tuple(size), interpolation=cv2.INTER_LINEAR)


def outputs_to_size(out: dict[str, np.ndarray], size: tuple[int, int]) -> dict[str, np.ndarray]:
    """Network outputs at W_net×H_net (d1, d2 H×W, flow H×W×2, float32 px) → the same at ``size`` (W_in, H_in):
    bilinear, d1, d2 and u × W_in / W_net, v × H_in / H_net. The outputs themselves when already that size."""
    h, w = out["d1"].shape
    if (w, h) == tuple(size):
        return out
    rx, ry = size[0] / w, size[1] / h
    flow = _resize_map(out["flow"], size)
    flow[..., 0] *= rx
    flow[..., 1] *= ry
    return {"d1": _resize_map(out["d1"], size) * np.float32(rx), "d2": _resize_map(out["d2"], size) * np.float32(rx),
            "flow": flow}
