"""Per-image devkit metrics: D1, D2, Fl and SF outliers, bg/fg/all, noc/occ, "est" columns.

Follows ``disparityErrorsOutlier``, ``flowErrorsOutlier`` and ``sceneFlowErrorsOutlier`` of the devkit's
``evaluate_scene_flow.cpp`` (docs/evaluation.md). The float arithmetic is the C++'s: differences, norms and
ratios in float32, each ratio compared with the *double* 0.05. Under NumPy 2's promotion rules a Python
float next to a float32 array is cast to float32, and float32(0.05) > 0.05 flips about one pixel in 10^5,
so the threshold is an explicit ``np.float64``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from distill.metrics.counts import Counts
from distill.metrics.interpolate import DISP_INVALID, FLOW_INVALID, fill_at

ABS_THRESH = np.float64(3.0)  # px  (#define ABS_THRESH 3.0)
REL_THRESH = np.float64(0.05)  # fraction of the GT magnitude (#define REL_THRESH 0.05), a double
KINDS = ("noc", "occ")

Pair = tuple[np.ndarray, np.ndarray]  # (values, valid)


def as_numpy(x) -> np.ndarray:
    """numpy view of a numpy array or a torch tensor (detached, on the CPU); torch is never imported here."""
    if hasattr(x, "detach"):
        x = x.detach().cpu().numpy()
    return np.asarray(x)


def disp_outliers(d_gt: np.ndarray, d_est: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Devkit disparity outliers: ``|Δ| > 3 and |Δ|/|d_gt| > 0.05``, float32 like the C++.

    d_gt, d_est: same-shape px arrays (d_est already interpolated). Returns (outliers bool, |Δ| float32).
    """
    d_gt = d_gt.astype(np.float32, copy=False)
    diff = np.abs(d_gt - d_est.astype(np.float32, copy=False))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = diff / np.abs(d_gt)
    return (diff > ABS_THRESH) & (ratio > REL_THRESH), diff


def flow_outliers(f_gt: np.ndarray, f_est: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Devkit flow outliers: ``f_dist > 3 and f_dist/f_mag > 0.05`` (end-point distance, float32).

    With f_mag = 0 the ratio is +inf (or NaN when f_dist = 0, which fails ``> 3`` anyway): an outlier iff f_dist > 3.
    f_gt, f_est: H×W×2 (u, v) px. Returns (outlier H×W bool, f_dist H×W float32).
    """
    f_gt = f_gt.astype(np.float32, copy=False)
    f_est = f_est.astype(np.float32, copy=False)
    du = f_gt[..., 0] - f_est[..., 0]
    dv = f_gt[..., 1] - f_est[..., 1]
    dist = np.sqrt(du * du + dv * dv)
    mag = np.sqrt(f_gt[..., 0] * f_gt[..., 0] + f_gt[..., 1] * f_gt[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = dist / mag
    return (dist > ABS_THRESH) & (ratio > REL_THRESH), dist


def count(err: np.ndarray, gt_valid: np.ndarray, est_valid: np.ndarray, fg: np.ndarray | None) -> Counts:
    """The 12 devkit counters of one image from same-shape bool arrays; fg = obj_map > 0, or None (all background)."""
    n = np.count_nonzero
    e = err & gt_valid
    est = gt_valid & est_valid
    ee = e & est_valid
    all_ = (n(e), n(gt_valid), n(ee), n(est))
    if fg is None:
        fg_ = (0, 0, 0, 0)
    else:
        fg_ = (n(e & fg), n(gt_valid & fg), n(ee & fg), n(est & fg))
    bg_ = tuple(a - f for a, f in zip(all_, fg_, strict=True))
    return Counts(*(int(x) for x in (*bg_, *fg_, *all_)))


@dataclass(frozen=True)
class EpeSum:
    """Sum of per-pixel errors (px) and the pixel count, so EPE pools over images pixel-weighted."""

    total: float = 0.0
    n: int = 0

    def __add__(self, other: EpeSum) -> EpeSum:
        return EpeSum(self.total + other.total, self.n + other.n)

    @property
    def mean(self) -> float:
        return self.total / self.n if self.n else float("nan")


def _disp_pred(pair: Pair) -> tuple[np.ndarray, np.ndarray]:
    values = as_numpy(pair[0]).astype(np.float32, copy=False)
    valid = as_numpy(pair[1]).astype(bool, copy=False) if pair[1] is not None else np.ones(values.shape, bool)
    # The devkit's isValid is d >= 0 (invalid is stored as −1); NaN never counts as an estimate.
    valid = valid & np.isfinite(values) & (values >= 0)
    return values, valid


def _flow_pred(pair: Pair) -> tuple[np.ndarray, np.ndarray]:
    values = as_numpy(pair[0]).astype(np.float32, copy=False)
    valid = as_numpy(pair[1]).astype(bool, copy=False) if pair[1] is not None else np.ones(values.shape[:2], bool)
    return values, valid & np.isfinite(values).all(axis=-1)


def _check_shape(name: str, arr: np.ndarray, shape: tuple[int, ...]) -> None:
    if arr.shape[:2] != shape:
        raise ValueError(f"{name}: shape {arr.shape[:2]} differs from the GT's {shape}")


def evaluate_sample_detailed(
    gt: Mapping[str, Pair], pred: Mapping[str, Pair], obj_map: np.ndarray | None = None
) -> tuple[dict[str, Counts], dict[str, EpeSum]]:
    """``evaluate_sample`` plus the EPE sums (interpolated estimate vs GT over GT-valid pixels) per metric.

    Only pixels valid in some GT map can count, so everything after the interpolation's row scans runs
    on those pixels alone (about a fifth of a KITTI image), gathered once by flat index.
    """
    gt_np = {k: (as_numpy(v[0]), as_numpy(v[1]).astype(bool, copy=False)) for k, v in gt.items()}
    if not gt_np:
        raise ValueError("no GT maps given")
    shape = next(iter(gt_np.values()))[1].shape
    for k, (values, valid) in gt_np.items():
        _check_shape(f"GT {k}", valid, shape)
        _check_shape(f"GT {k} values", values, shape)
    union = np.logical_or.reduce([valid for _, valid in gt_np.values()])
    idx = np.flatnonzero(union)
    fg = None
    if obj_map is not None:
        obj = as_numpy(obj_map)
        _check_shape("obj_map", obj, shape)
        fg = obj.ravel()[idx] > 0
    est: dict[str, np.ndarray] = {}  # interpolated estimate at idx: (N,) disparity or (N, 2) flow
    est_valid: dict[str, np.ndarray] = {}  # the submission's own validity at idx
    for key in ("disp_0", "disp_1", "flow"):
        if key not in pred:
            continue
        values, valid = _flow_pred(pred[key]) if key == "flow" else _disp_pred(pred[key])
        _check_shape(f"prediction {key}", values, shape)
        missing = FLOW_INVALID if key == "flow" else DISP_INVALID
        chans = values if key == "flow" else values[..., None]
        chans = np.where(valid[..., None], chans, missing).astype(np.float32, copy=False)
        filled, _ = fill_at(chans, valid, idx)
        est[key] = filled if key == "flow" else filled[:, 0]
        est_valid[key] = valid.ravel()[idx]

    counts: dict[str, Counts] = {}
    epe: dict[str, EpeSum] = {}
    for kind in KINDS:
        errs: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # key -> (outliers, GT valid), at idx
        for key, gt_name in (("disp_0", f"disp_{kind}_0"), ("disp_1", f"disp_{kind}_1"), ("flow", f"flow_{kind}")):
            if key not in est or gt_name not in gt_np:
                continue
            values, valid = gt_np[gt_name]
            valid = valid.ravel()[idx]
            if key == "flow":
                err, dist = flow_outliers(values.reshape(-1, 2)[idx], est[key])
            else:
                err, dist = disp_outliers(values.ravel()[idx], est[key])
            errs[key] = (err, valid)
            counts[gt_name] = count(err, valid, est_valid[key], fg)
            epe[gt_name] = EpeSum(float(dist[valid].sum(dtype=np.float64)), int(np.count_nonzero(valid)))
        if len(errs) == 3:
            sf_err = errs["disp_0"][0] | errs["disp_1"][0] | errs["flow"][0]
            sf_valid = errs["disp_0"][1] & errs["disp_1"][1] & errs["flow"][1]
            # Devkit quirk: the SF "est" columns and density use disp_0's validity alone.
            counts[f"scene_flow_{kind}"] = count(sf_err, sf_valid, est_valid["disp_0"], fg)
    return counts, epe


def evaluate_sample(
    gt: Mapping[str, Pair], pred: Mapping[str, Pair], obj_map: np.ndarray | None = None
) -> dict[str, Counts]:
    """Devkit counters of one image.

    Args:
        gt: GT folder name (disp_noc_0, disp_occ_0, disp_noc_1, disp_occ_1, flow_noc, flow_occ) ->
            (values, valid): disparities H×W px, flow H×W×2 (u, v) px; valid H×W bool.
        pred: "disp_0", "disp_1", "flow" -> (values, valid) in the same units (valid may be None: all valid).
            Missing estimates are filled by the devkit's background interpolation before scoring.
        obj_map: H×W (0 background, > 0 foreground) or None (every pixel background).
    Returns:
        metric name (disp_noc_0, ..., scene_flow_occ) -> Counts, for the metrics computable from what is given.
    """
    return evaluate_sample_detailed(gt, pred, obj_map)[0]
