"""OpenCV stereo for the weight-free teacher: StereoSGBM on (L, R) plus a left-right consistency check.

All arrays are one sample, H×W, on the left-image grid, disparities in positive pixels (docs/design.md).
The right view's disparity comes from SGBM on the mirrored pair (fliplr(R), fliplr(L)), which is what
``ximgproc.createRightMatcher`` does internally; contrib is not installed, so we do it by hand.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

_MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "sgbm_3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}


@dataclass(frozen=True)
class StereoConfig:
    """StereoSGBM knobs (OpenCV units: P1/P2 = factor · channels · block²) and the LR check.

    ``pad_left``: replicate-pad both images by ``num_disparities`` columns on the left so that the
    first ``num_disparities`` columns of L1 (which SGBM otherwise leaves empty) get an estimate.
    ``lr_max_diff``: a left pixel is valid when |d_L(x) − d_R(x − d_L(x))| ≤ this (px); ≤ 0 disables.
    """

    # Defaults tuned on the real KITTI samples (docs/teachers_opencv.md): gray, block 7, P1/P2 16/64, uniqueness 5.
    num_disparities: int = 192
    block_size: int = 7
    p1_factor: int = 16
    p2_factor: int = 64
    mode: str = "sgbm_3way"
    uniqueness_ratio: int = 5
    speckle_window: int = 100
    speckle_range: int = 2
    pre_filter_cap: int = 63
    color: bool = False
    pad_left: bool = True
    lr_max_diff: float = 1.0

    def __post_init__(self) -> None:
        if self.num_disparities <= 0 or self.num_disparities % 16:
            raise ValueError(f"num_disparities must be a positive multiple of 16, got {self.num_disparities}")
        if self.block_size < 1 or self.block_size % 2 == 0:
            raise ValueError(f"block_size must be odd and ≥ 1, got {self.block_size}")
        if self.mode not in _MODES:
            raise ValueError(f"mode must be one of {sorted(_MODES)}, got {self.mode!r}")


def _matcher(cfg: StereoConfig) -> cv2.StereoSGBM:
    cn = 3 if cfg.color else 1
    b2 = cfg.block_size**2
    return cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=cfg.num_disparities,
        blockSize=cfg.block_size,
        P1=cfg.p1_factor * cn * b2,
        P2=cfg.p2_factor * cn * b2,
        disp12MaxDiff=-1,  # our own LR check below replaces OpenCV's (which needs no right matcher but is cruder)
        preFilterCap=cfg.pre_filter_cap,
        uniquenessRatio=cfg.uniqueness_ratio,
        speckleWindowSize=cfg.speckle_window,
        speckleRange=cfg.speckle_range,
        mode=_MODES[cfg.mode],
    )


def _prep(img: np.ndarray, cfg: StereoConfig) -> np.ndarray:
    # Channel order does not matter to SGBM (a sum over channels), so RGB goes in as is.
    out = img if cfg.color else cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(out)


def sgbm_left(left: np.ndarray, right: np.ndarray, cfg: StereoConfig) -> tuple[np.ndarray, np.ndarray]:
    """Left-view disparity. left, right: H×W×3 uint8 RGB. Returns (H×W float32 px ≥ 0, H×W bool has-estimate)."""
    lft, rgt = _prep(left, cfg), _prep(right, cfg)
    pad = cfg.num_disparities if cfg.pad_left else 0
    if pad:
        lft = cv2.copyMakeBorder(lft, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
        rgt = cv2.copyMakeBorder(rgt, 0, 0, pad, 0, cv2.BORDER_REPLICATE)
    raw = _matcher(cfg).compute(lft, rgt)[:, pad:]  # int16, 1/16 px; invalid = (minDisparity − 1)·16 = −16
    has = raw >= 0
    disp = np.where(has, raw.astype(np.float32) / 16.0, np.float32(0.0))
    return disp.astype(np.float32), has


def sgbm_right(left: np.ndarray, right: np.ndarray, cfg: StereoConfig) -> tuple[np.ndarray, np.ndarray]:
    """Right-view disparity (positive px, R(x) matches L(x + d)), via SGBM on the mirrored pair."""
    d, has = sgbm_left(np.ascontiguousarray(right[:, ::-1]), np.ascontiguousarray(left[:, ::-1]), cfg)
    return np.ascontiguousarray(d[:, ::-1]), np.ascontiguousarray(has[:, ::-1])


def lr_check(
    d_left: np.ndarray, has_left: np.ndarray, d_right: np.ndarray, has_right: np.ndarray, max_diff: float
) -> tuple[np.ndarray, np.ndarray]:
    """Left-right consistency. Returns (valid H×W bool, confidence H×W float32 in [0, 1], 0 where invalid).

    Confidence = exp(−½ (e / max_diff)²) with e the LR disagreement in px (1 at e = 0, 0.61 at the threshold).
    """
    h, w = d_left.shape
    xs = np.arange(w, dtype=np.float32)[None, :]
    xr = np.rint(xs - d_left).astype(np.int64)
    inside = (xr >= 0) & (xr < w)
    xr_c = np.clip(xr, 0, w - 1)
    rows = np.arange(h)[:, None]
    dr = d_right[rows, xr_c]
    err = np.abs(d_left - dr)
    valid = has_left & inside & has_right[rows, xr_c]
    sigma = max(float(max_diff), 1e-6)
    if max_diff > 0:
        valid &= err <= max_diff
    conf = np.exp(-0.5 * (err / sigma) ** 2).astype(np.float32)
    conf[~valid] = 0.0
    return valid, conf


def stereo(left: np.ndarray, right: np.ndarray, cfg: StereoConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SGBM disparity with LR validity. Returns (disp H×W float32 px, valid H×W bool, confidence H×W float32)."""
    d_l, has_l = sgbm_left(left, right, cfg)
    if cfg.lr_max_diff <= 0:
        return d_l, has_l, has_l.astype(np.float32)
    d_r, has_r = sgbm_right(left, right, cfg)
    valid, conf = lr_check(d_l, has_l, d_r, has_r, cfg.lr_max_diff)
    return d_l, valid, conf
