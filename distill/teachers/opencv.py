"""The default, weight-free teacher: OpenCV SGBM for D1 and D2, DIS for F1, consistency checks for validity.

Per sample (docs/design.md conventions, all on the L1 grid, positive px):
    D1 = SGBM(L1, R1);  valid where the left-right check passes.
    F1 = DIS(L1 → L2);  valid where the forward-backward check passes and x + F1 stays in the frame.
    D2 = SGBM(L2, R2) backward-warped through F1 (D_{1←2}, an absolute disparity, KITTI disp_1);
         valid where F1 is valid and the warped taps of the L2 disparity passed their LR check.
Confidences are in [0, 1] (0 where invalid): LR agreement for D1, FB agreement for F1, their product for D2.
Invalid pixels carry 0. No torch: this module imports only numpy and cv2.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import cv2
import numpy as np

from distill.labels.schema import Labels
from distill.teachers.base import TeacherInfo, check_batch, check_device, config_digest, inference_mode
from distill.teachers.opencv_flow import FlowConfig, flow_with_check
from distill.teachers.opencv_stereo import StereoConfig, stereo
from distill.teachers.warp import backward_warp


@dataclass(frozen=True)
class OpenCVConfig:
    """Every knob of the OpenCV teacher; its config_digest goes into each manifest row.

    ``threads``: cv2.setNumThreads for the calls (0 = OpenCV's default); results do not depend on it.
    ``d2_min_weight``: share of bilinear weight that must come from LR-valid L2 pixels for D2 to be valid.
    """

    stereo: StereoConfig = field(default_factory=StereoConfig)
    flow: FlowConfig = field(default_factory=FlowConfig)
    d2_min_weight: float = 0.75
    threads: int = 0


def _check_device(device: str) -> str:
    dev = check_device(device)
    if dev != "cpu":
        # opencv-python-headless ships without CUDA; the teacher still works, on the CPU.
        warnings.warn(f"the opencv teacher runs on the CPU only; ignoring device {dev!r}", stacklevel=3)
    return "cpu"


class OpenCVTeacher:
    """SGBM + DIS teacher. ``predict`` takes N×H×W×3 uint8 RGB batches and returns N ``Labels``."""

    name = "opencv"
    version = f"1.0+cv{cv2.__version__}"
    components = ("d1", "d2", "flow")

    def __init__(self, config: OpenCVConfig | None = None, device: str = "cpu", **_: object) -> None:
        self.config = config if config is not None else OpenCVConfig()
        self.device = _check_device(device)

    @classmethod
    def describe(cls) -> TeacherInfo:
        """The static info of the default configuration (what ``distill teachers list`` shows)."""
        return cls().info()

    def info(self) -> TeacherInfo:
        return TeacherInfo(
            name=self.name,
            version=self.version,
            components=self.components,
            extras=("valid", "confidence"),
            parameters=0,
            weights_loaded=True,  # nothing to load: weight-free
            weights_available=True,
            weights_sha256=None,
            device=self.device,
        )

    def config_hash(self) -> str:
        return config_digest(self.config)

    def to(self, device: str) -> OpenCVTeacher:
        self.device = _check_device(device)
        return self

    def predict(self, l1: np.ndarray, r1: np.ndarray, l2: np.ndarray, r2: np.ndarray) -> list[Labels]:
        """Label a batch. Each input N×H×W×3 uint8 RGB; returns N Labels (d1, d2, flow, valid, confidence)."""
        n, _, _ = check_batch(l1, r1, l2, r2)
        old = cv2.getNumThreads()
        if self.config.threads:
            cv2.setNumThreads(self.config.threads)
        try:
            with inference_mode():
                return [self.predict_one(l1[i], r1[i], l2[i], r2[i]) for i in range(n)]
        finally:
            cv2.setNumThreads(old)

    def predict_one(self, l1: np.ndarray, r1: np.ndarray, l2: np.ndarray, r2: np.ndarray) -> Labels:
        """One sample: each input H×W×3 uint8 RGB."""
        cfg = self.config
        d1, v1, c1 = stereo(l1, r1, cfg.stereo)
        flow, vf, cf = flow_with_check(l1, l2, cfg.flow)
        d2_t2, v2_t2, c2_t2 = stereo(l2, r2, cfg.stereo)
        # D_{1←2}: read the t+1 disparity where each L1 pixel lands in L2; only LR-valid taps contribute.
        d2, ok2 = backward_warp(d2_t2, flow, valid=v2_t2, min_weight=cfg.d2_min_weight)
        c2_w, _ = backward_warp(c2_t2, flow)
        v2 = ok2 & vf
        c2 = np.where(v2, np.clip(c2_w, 0.0, 1.0) * cf, 0.0).astype(np.float32)
        labels = Labels(
            d1=np.where(v1, d1, 0.0).astype(np.float32),
            d2=np.where(v2, d2, 0.0).astype(np.float32),
            flow=np.where(vf[..., None], flow, 0.0).astype(np.float32),
            valid={"d1": v1, "d2": v2, "flow": vf},
            confidence={"d1": c1, "d2": c2, "flow": cf},
        )
        return labels.validate(self.name)
