"""End-point errors: per component on KITTI-style (values, valid) maps, and DWARF's FlyingThings3D EPE.

FlyingThings3D (the official code's ``sceneflow/test/tester.py``; docs/evaluation.md): the error is |Δ| for
disparities and the L2 distance for flow, averaged over **all pixels with no occlusion or validity mask**,
per image, then averaged over images. "bad" is the fraction of pixels with error ≥ 3 px (the code accepts
a 5 % term as an argument and ignores it). D2's EPE is that of the absolute D_{1←2} (disparity +
disparity_change), not of the change.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from distill.metrics.outliers import as_numpy

FT3D_BAD_THRESH = 3.0  # px, ">= 3" in the official tester


def disp_error(d_est, d_gt) -> np.ndarray:
    """|d_est − d_gt|, H×W float32 px."""
    return np.abs(as_numpy(d_est).astype(np.float32) - as_numpy(d_gt).astype(np.float32))


def flow_error(f_est, f_gt) -> np.ndarray:
    """End-point distance ‖f_est − f_gt‖₂ of H×W×2 (u, v) flows, H×W float32 px."""
    d = as_numpy(f_est).astype(np.float32) - as_numpy(f_gt).astype(np.float32)
    return np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1])


def epe(err: np.ndarray, valid=None) -> float:
    """Mean of a per-pixel error map over ``valid`` (H×W bool; None = every pixel). NaN when nothing is valid."""
    err = as_numpy(err)
    if valid is not None:
        err = err[as_numpy(valid).astype(bool)]
    return float(err.mean(dtype=np.float64)) if err.size else float("nan")


def epe_disp(d_est, d_gt, valid=None) -> float:
    """Disparity EPE (px) over ``valid``."""
    return epe(disp_error(d_est, d_gt), valid)


def epe_flow(f_est, f_gt, valid=None) -> float:
    """Flow EPE (px) over ``valid``."""
    return epe(flow_error(f_est, f_gt), valid)


def ft3d_epe(pred: Mapping[str, np.ndarray], gt: Mapping[str, np.ndarray]) -> dict[str, float]:
    """DWARF's FlyingThings3D metrics of one image, unmasked.

    Args:
        pred, gt: "d1" H×W, "d2" H×W (absolute D_{1←2}), "flow" H×W×2, in px (either sign convention,
            as long as both use the same one).
    Returns:
        epe_d1, epe_d2, epe_flow (px) and bad_d1, bad_d2, bad_flow (fraction of pixels with error ≥ 3 px),
        for the keys present in both.
    """
    out: dict[str, float] = {}
    for key, fn in (("d1", disp_error), ("d2", disp_error), ("flow", flow_error)):
        if key in pred and key in gt:
            err = fn(pred[key], gt[key])
            out[f"epe_{key}"] = float(err.mean(dtype=np.float64))
            out[f"bad_{key}"] = float(np.count_nonzero(err >= FT3D_BAD_THRESH) / err.size)
    return out


def ft3d_mean(per_image: Iterable[Mapping[str, float]]) -> dict[str, float]:
    """Mean over images of ``ft3d_epe`` results (the official code averages per-image numbers)."""
    rows = list(per_image)
    if not rows:
        return {}
    return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
