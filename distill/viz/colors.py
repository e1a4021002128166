"""Pictures of flow, disparity and their errors: pure functions, array in, H×W×3 uint8 RGB out.

- ``flow_to_color``: the Middlebury colour wheel (Baker et al. 2011; 55 hues RY 15, YG 6, GC 4, CB 11,
  BM 13, MR 6; colorcode.cpp), saturation by magnitude / max_flow; missing pixels black. (The devkit's own
  ``io_flow.h writeFalseColors`` is another map, an HSV one saturating at max_flow / 8.)
- ``disp_to_color``: the devkit's disparity false colours (``io_disp.h writeFalseColors``: a piecewise
  linear 8-colour map over d / max_disp, black → blue → red → ... → white); missing pixels black.
- ``disp_error_image`` / ``flow_error_image``: the devkit's ``errorImage(..., log_colors=true)``: the
  normalised error ``min(err / 3, 20 * err / |gt|)`` (1 = the outlier threshold) binned into the 10-entry
  log colour table ``LC`` of ``log_colormap.h`` (blue = good ... red = bad), halved in brightness where the
  pixel is not in the noc GT, each GT pixel painted as a 3×3 block in raster order like the C++.
  The estimate is interpolated first, as the devkit scores it, when its validity is given.

- ``NO_GT`` / ``NO_ESTIMATE``: the greys of pixels without GT and without an estimate; neither occurs in the maps
  above. ``painted`` is where an error image has colour (every GT pixel's 3×3 block).

Training logs reuse these on numpy arrays (or torch tensors, via ``.detach().cpu().numpy()``).
"""

from __future__ import annotations

import cv2
import numpy as np

from distill.metrics.interpolate import interpolate_disparity, interpolate_flow
from distill.metrics.outliers import as_numpy

# log_colormap.h: [lower, upper) of the normalised error, then R, G, B.
LOG_COLORS = np.array([
    [0.0, 0.0625, 49, 54, 149],
    [0.0625, 0.125, 69, 117, 180],
    [0.125, 0.25, 116, 173, 209],
    [0.25, 0.5, 171, 217, 233],
    [0.5, 1.0, 224, 243, 248],
    [1.0, 2.0, 254, 224, 144],
    [2.0, 4.0, 253, 174, 97],
    [4.0, 8.0, 244, 109, 67],
    [8.0, 16.0, 215, 48, 39],
    [16.0, 1e9, 165, 0, 38],
], dtype=np.float64)  # fmt: skip

# io_disp.h writeFalseColors: R, G, B in {0, 1} and a relative bin width.
_DISP_MAP = np.array([[0, 0, 0, 114], [0, 0, 1, 185], [1, 0, 0, 114], [1, 0, 1, 174],
                      [0, 1, 0, 114], [0, 1, 1, 185], [1, 1, 0, 114], [1, 1, 1, 0]], dtype=np.float32)
NO_GT = (64, 64, 64)
NO_ESTIMATE = (160, 160, 160)


def _colorwheel() -> np.ndarray:
    """55×3 Middlebury hues (float 0..255), as ``makecolorwheel`` of colorcode.cpp: a rising channel is
    ``floor(255·i/n)``, a falling one ``255 − floor(255·i/n)``."""
    segs = [(15, 1, 0, +1), (6, 0, 1, -1), (4, 2, 1, +1), (11, 1, 2, -1), (13, 0, 2, +1), (6, 2, 0, -1)]
    rows = []
    for n, moving, full, sign in segs:  # channel ``full`` stays 255, channel ``moving`` rises or falls
        ramp = np.floor(255.0 * np.arange(n) / n)
        seg = np.zeros((n, 3))
        seg[:, full] = 255.0
        seg[:, moving] = ramp if sign > 0 else 255.0 - ramp
        rows.append(seg)
    return np.concatenate(rows)


_WHEEL = _colorwheel()


def flow_to_color(flow, max_flow: float | None = None, valid=None) -> np.ndarray:
    """H×W×2 (u, v) px → H×W×3 uint8 RGB in the Middlebury wheel; max_flow defaults to the largest valid magnitude."""
    f = as_numpy(flow).astype(np.float64)
    u, v = f[..., 0], f[..., 1]
    ok = np.isfinite(u) & np.isfinite(v)
    if valid is not None:
        ok &= as_numpy(valid).astype(bool)
    u, v = np.where(ok, u, 0.0), np.where(ok, v, 0.0)
    mag = np.sqrt(u * u + v * v)
    if max_flow is None:
        max_flow = float(mag[ok].max()) if ok.any() else 1.0
    rad = mag / max(max_flow, 1e-9)
    n = len(_WHEEL)
    fk = (np.arctan2(-v, -u) / np.pi + 1) / 2 * (n - 1)
    k0 = np.floor(fk).astype(np.int64) % n
    k1 = (k0 + 1) % n
    frac = (fk - np.floor(fk))[..., None]
    col = ((1 - frac) * _WHEEL[k0] + frac * _WHEEL[k1]) / 255.0
    inside = (rad <= 1)[..., None]
    col = np.where(inside, 1 - rad[..., None] * (1 - col), col * 0.75)
    out = np.floor(255 * np.clip(col, 0, 1)).astype(np.uint8)
    out[~ok] = 0
    return out


def disp_to_color(disp, valid=None, max_disp: float | None = None) -> np.ndarray:
    """H×W disparity px → H×W×3 uint8 RGB with the devkit's colours; max_disp defaults to max(largest valid, 1)."""
    d = as_numpy(disp).astype(np.float32)
    ok = np.isfinite(d) & (d >= 0)
    if valid is not None:
        ok &= as_numpy(valid).astype(bool)
    d = np.where(ok, d, np.float32(-1))  # the devkit's "missing", which maps to black
    if max_disp is None or max_disp <= 1:
        max_disp = max(float(d.max()), 1.0)
    total = _DISP_MAP[:, 3].sum()
    weights = total / _DISP_MAP[:7, 3]
    cumsum = np.concatenate([[0], np.cumsum(_DISP_MAP[:7, 3] / total)]).astype(np.float32)
    val = np.clip(d / np.float32(max_disp), 0, 1)
    i = np.minimum(np.searchsorted(cumsum[1:], val, side="right"), 6)  # first i with val < cumsum[i+1]
    w = (1.0 - (val - cumsum[i]) * weights[i])[..., None]
    rgb = (w * _DISP_MAP[i, :3] + (1 - w) * _DISP_MAP[i + 1, :3]) * 255.0
    return rgb.astype(np.uint8)


def _log_color(n_err: np.ndarray) -> np.ndarray:
    n_err = n_err.astype(np.float32)
    out = np.zeros((*n_err.shape, 3), np.uint8)  # NaN (0/0) falls in no bin: png++'s default pixel, black
    for lo, hi, r, g, b in LOG_COLORS:
        out[(n_err >= np.float32(lo)) & (n_err < np.float32(hi))] = (r, g, b)
    return out


def _paint(colors: np.ndarray, src: np.ndarray) -> np.ndarray:
    """The devkit's 3×3 painting: every source pixel (not on the border) sets its 3×3 block, later ones win."""
    h, w = src.shape
    src = src.copy()
    src[0], src[-1], src[:, 0], src[:, -1] = False, False, False, False
    img = np.zeros((h, w, 3), np.uint8)
    # Target p takes source q = p − (dy, dx); raster order makes the largest q win, so paint the smallest first.
    for dy in (1, 0, -1):
        for dx in (1, 0, -1):
            ty, tx = slice(max(dy, 0), h + min(dy, 0)), slice(max(dx, 0), w + min(dx, 0))
            sy, sx = slice(max(-dy, 0), h + min(-dy, 0)), slice(max(-dx, 0), w + min(-dx, 0))
            m = src[sy, sx]
            img[ty, tx][m] = colors[sy, sx][m]
    return img


def painted(gt_valid) -> np.ndarray:
    """H×W bool: the pixels an error image colours, the 3×3 blocks of the GT pixels off the image border."""
    src = as_numpy(gt_valid).astype(bool).copy()
    src[0], src[-1], src[:, 0], src[:, -1] = False, False, False, False
    return cv2.dilate(src.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)


def _error_image(err: np.ndarray, mag: np.ndarray, gt_valid, noc_valid) -> np.ndarray:
    e, m = err.astype(np.float64), mag.astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        n_err = np.minimum(e / 3.0, 20.0 * e / m)
    colors = _log_color(n_err)
    if noc_valid is not None:
        outside = ~as_numpy(noc_valid).astype(bool)
        colors[outside] = colors[outside] // 2  # (uint8)(c * 0.5)
    return _paint(colors, as_numpy(gt_valid).astype(bool))


def disp_error_image(d_est, d_gt, gt_valid, noc_valid=None, est_valid=None) -> np.ndarray:
    """Devkit log-colour disparity error map, H×W×3 uint8 RGB.

    d_est, d_gt: H×W px. gt_valid: the occ (all) GT mask; noc_valid: the noc mask (pixels outside it are
    drawn at half brightness). est_valid: if given, d_est is first interpolated as the devkit does.
    """
    d_est = as_numpy(d_est).astype(np.float32)
    if est_valid is not None:
        d_est = interpolate_disparity(d_est, as_numpy(est_valid).astype(bool))
    d_gt = as_numpy(d_gt).astype(np.float32)
    return _error_image(np.abs(d_est - d_gt), np.abs(d_gt), gt_valid, noc_valid)


def flow_error_image(f_est, f_gt, gt_valid, noc_valid=None, est_valid=None) -> np.ndarray:
    """Devkit log-colour flow error map (end-point error vs GT magnitude), H×W×3 uint8 RGB; arguments as above."""
    f_est = as_numpy(f_est).astype(np.float32)
    if est_valid is not None:
        f_est, _ = interpolate_flow(f_est, as_numpy(est_valid).astype(bool))
    f_gt = as_numpy(f_gt).astype(np.float32)
    d = f_est - f_gt
    err = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1])
    mag = np.sqrt(f_gt[..., 0] * f_gt[..., 0] + f_gt[..., 1] * f_gt[..., 1])
    return _error_image(err, mag, gt_valid, noc_valid)
