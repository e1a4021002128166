"""The devkit's ``interpolateBackground()`` (io_disp.h / io_flow.h), vectorised.

What the C++ does, per map (docs/evaluation.md):
1. Each row: a run of invalid pixels with a valid pixel on *both* sides takes ``min(left, right)``
   (the background, i.e. the smaller disparity; for flow u and v take their own min).
2. The same row: pixels left of the first valid pixel copy it; pixels right of the last valid copy that.
3. Each column: top/bottom extrapolation from the first/last valid pixel. After step 2 a row is either
   fully valid or fully empty, so this fills the empty rows above the first and below the last
   non-empty row. Empty rows *between* non-empty rows are not filled by the devkit.
4. Anything still invalid keeps −1 (disparity) or 0 (flow).

No per-pixel Python loops: the nearest valid pixel to the left/right of every pixel comes from
``np.maximum.accumulate`` over column indices (and its mirror), which gives the run fills in one gather,
and ``fill_at`` computes the filled values only at the pixels an evaluation reads (the GT-valid ones).
"""

from __future__ import annotations

import numpy as np

DISP_INVALID = np.float32(-1.0)  # io_disp.h setInvalid
FLOW_INVALID = np.float32(0.0)  # io_flow.h readFlowField stores 0 where blue == 0


def _neighbours(valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel, the column of the nearest valid pixel at or left of it (−1 if none) and at or right of it (W if none).

    valid: H×W bool. Returns two H×W int32 arrays.
    """
    h, w = valid.shape
    cols = np.arange(w, dtype=np.int32)
    left = np.where(valid, cols, np.int32(-1))
    np.maximum.accumulate(left, axis=1, out=left)
    right = np.where(valid, cols, np.int32(w))[:, ::-1]
    right = np.minimum.accumulate(right, axis=1)[:, ::-1]
    return left, right


def fill_at(values: np.ndarray, valid: np.ndarray, idx: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The devkit's interpolated values at flat pixel indices ``idx`` (all pixels when None).

    Every filled pixel copies, or takes the min of, pixels of its own row, except in the empty rows above
    the first (below the last) non-empty row, which copy that row. So a pixel's value is the row fill at
    (clamped row, same column), and evaluation only needs it at the GT-valid pixels.

    Args:
        values: H×W×C float32 (C = 1 disparity, 2 flow); invalid pixels hold the devkit's "missing" value.
        valid: H×W bool.
        idx: 1-D int array of flat pixel indices (row * W + col).
    Returns:
        (N×C float32 values, N bool validity after filling); unfillable pixels keep their input value.
    """
    h, w, c = values.shape
    flat = values.reshape(h * w, c)
    if idx is None:
        idx = np.arange(h * w, dtype=np.int64)
    if valid.all():
        return flat[idx], np.ones(len(idx), dtype=bool)
    row_ok = valid.any(axis=1)
    r = idx // w
    col = idx - r * w
    if row_ok.any():
        first, last = int(np.argmax(row_ok)), h - 1 - int(np.argmax(row_ok[::-1]))
        r = np.clip(r, first, last)  # column extrapolation to the top and bottom
    ok = row_ok[r]
    left, right = _neighbours(valid)
    src = r * w + col
    lc, rc = left.ravel()[src], right.ravel()[src]
    lv = flat[r * w + np.maximum(lc, 0)]
    rv = flat[r * w + np.minimum(rc, w - 1)]
    # Interior holes: min of both neighbours; leading holes copy the first valid pixel (rv), trailing the
    # last (lv). A valid pixel is its own left and right neighbour, so min(lv, rv) leaves it unchanged.
    out = np.where((lc >= 0)[:, None], np.where((rc < w)[:, None], np.minimum(lv, rv), lv), rv)
    out[~ok] = flat[idx[~ok]]
    return out, ok


def interpolate_disparity(disp: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Devkit background interpolation of a disparity map.

    Args:
        disp: H×W disparity in px (values at invalid pixels are ignored).
        valid: H×W bool, True where the estimate exists.
    Returns:
        H×W float32, every pixel filled; pixels the devkit cannot fill hold −1.
    """
    valid = np.asarray(valid, dtype=bool)
    d = np.where(valid, np.asarray(disp, dtype=np.float32), DISP_INVALID).astype(np.float32, copy=False)
    filled, _ = fill_at(d[..., None], valid)
    return filled.reshape(d.shape)


def interpolate_flow(flow: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Devkit background interpolation of a flow field.

    Args:
        flow: H×W×2 (u, v) px; values at invalid pixels are ignored.
        valid: H×W bool.
    Returns:
        (H×W×2 float32 filled flow, H×W bool validity after filling); unfillable pixels hold (0, 0).
    """
    valid = np.asarray(valid, dtype=bool)
    f = np.where(valid[..., None], np.asarray(flow, dtype=np.float32), FLOW_INVALID).astype(np.float32, copy=False)
    filled, ok = fill_at(f, valid)
    return filled.reshape(f.shape), ok.reshape(valid.shape)
