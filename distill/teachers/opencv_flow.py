"""OpenCV dense optical flow for the weight-free teacher: DIS or Farneback, plus forward-backward consistency.

Flow is L1 → L2 in pixels, H×W×2 (u right, v down), on the L1 grid (docs/design.md). OpenCV's
``calc(I0, I1)`` returns exactly that: I0(x) ≈ I1(x + f(x)).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from distill.teachers.warp import backward_warp

_DIS_PRESETS = {
    "ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
    "fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
    "medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM,
}


@dataclass(frozen=True)
class FlowConfig:
    """Dense-flow knobs. ``method``: "dis" or "farneback".

    DIS: ``preset`` sets every parameter; any field given as not None overrides the preset's value.
    FB check (Sundaram et al. 2010): valid when |f + b_w|² ≤ fb_alpha·(|f|² + |b_w|²) + fb_beta,
    b_w = backward flow sampled at x + f; pixels whose x + f leaves the frame are invalid. fb_beta ≤ 0 disables.
    """

    # Default: DIS MEDIUM refined down to full resolution (finest scale 0) with patch stride 2, the best
    # flow the benchmark allowed among DIS presets and Farneback (docs/teachers_opencv.md).
    method: str = "dis"
    preset: str = "medium"
    finest_scale: int | None = 0
    patch_size: int | None = None
    patch_stride: int | None = 2
    gd_iterations: int | None = None
    var_iterations: int | None = None
    var_alpha: float | None = None
    var_delta: float | None = None
    var_gamma: float | None = None
    # Farneback (cv2.calcOpticalFlowFarneback positional parameters)
    fb_pyr_scale: float = 0.5
    fb_levels: int = 5
    fb_winsize: int = 15
    fb_iterations: int = 3
    fb_poly_n: int = 5
    fb_poly_sigma: float = 1.2
    # forward-backward consistency
    fb_alpha: float = 0.01
    fb_beta: float = 0.5

    def __post_init__(self) -> None:
        if self.method not in ("dis", "farneback"):
            raise ValueError(f"flow method must be 'dis' or 'farneback', got {self.method!r}")
        if self.preset not in _DIS_PRESETS:
            raise ValueError(f"DIS preset must be one of {sorted(_DIS_PRESETS)}, got {self.preset!r}")


def _dis(cfg: FlowConfig) -> cv2.DISOpticalFlow:
    dis = cv2.DISOpticalFlow_create(_DIS_PRESETS[cfg.preset])
    setters = {
        "finest_scale": dis.setFinestScale,
        "patch_size": dis.setPatchSize,
        "patch_stride": dis.setPatchStride,
        "gd_iterations": dis.setGradientDescentIterations,
        "var_iterations": dis.setVariationalRefinementIterations,
        "var_alpha": dis.setVariationalRefinementAlpha,
        "var_delta": dis.setVariationalRefinementDelta,
        "var_gamma": dis.setVariationalRefinementGamma,
    }
    for field, setter in setters.items():
        value = getattr(cfg, field)
        if value is not None:
            setter(value)
    return dis


def dense_flow(i0: np.ndarray, i1: np.ndarray, cfg: FlowConfig) -> np.ndarray:
    """Flow I0 → I1. i0, i1: H×W×3 uint8 RGB. Returns H×W×2 float32 px."""
    g0 = cv2.cvtColor(i0, cv2.COLOR_RGB2GRAY)
    g1 = cv2.cvtColor(i1, cv2.COLOR_RGB2GRAY)
    if cfg.method == "dis":
        flow = _dis(cfg).calc(g0, g1, None)
    else:
        flow = cv2.calcOpticalFlowFarneback(
            g0, g1, None, cfg.fb_pyr_scale, cfg.fb_levels, cfg.fb_winsize, cfg.fb_iterations,
            cfg.fb_poly_n, cfg.fb_poly_sigma, 0,
        )  # fmt: skip
    return np.ascontiguousarray(flow, dtype=np.float32)


def fb_check(fwd: np.ndarray, bwd: np.ndarray, alpha: float, beta: float) -> tuple[np.ndarray, np.ndarray]:
    """Forward-backward consistency. fwd, bwd: H×W×2. Returns (valid H×W bool, confidence H×W float32 in [0, 1]).

    Confidence = exp(−r) with r = |f + b_w|² / (alpha·(|f|² + |b_w|²) + beta): 1 for a perfect round trip,
    e^−1 ≈ 0.37 at the validity threshold; 0 where invalid.
    """
    b_w, inside = backward_warp(bwd, fwd)
    err2 = np.sum((fwd + b_w) ** 2, axis=-1)
    tol = alpha * (np.sum(fwd**2, axis=-1) + np.sum(b_w**2, axis=-1)) + max(beta, 1e-6)
    ratio = err2 / tol
    valid = inside if beta <= 0 else inside & (ratio <= 1.0)
    conf = np.exp(-ratio).astype(np.float32)
    conf[~valid] = 0.0
    return valid, conf


def flow_with_check(i0: np.ndarray, i1: np.ndarray, cfg: FlowConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Flow I0 → I1 with FB validity. Returns (flow H×W×2 float32, valid H×W bool, confidence H×W float32)."""
    fwd = dense_flow(i0, i1, cfg)
    if cfg.fb_beta <= 0:
        _, inside = backward_warp(np.zeros(fwd.shape[:2], np.float32), fwd)
        return fwd, inside, inside.astype(np.float32)
    bwd = dense_flow(i1, i0, cfg)
    valid, conf = fb_check(fwd, bwd, cfg.fb_alpha, cfg.fb_beta)
    return fwd, valid, conf
