"""``opencv-flow``: OpenCV dense flow alone as a teacher, F1 = DIS(L1 → L2) with its forward-backward check.

A flow teacher for the wrappers that need only flow (``flow-stereo``, ``compose``): it labels the flow component
only, in px on the L1 grid (u right, v down); valid where the FB check passes and x + F1 stays in the frame;
confidence exp(−r) of the FB residual (distill.teachers.opencv_flow.fb_check), 0 where invalid. R1 and R2 are
not read. Weight-free, CPU only, no torch.
"""

from __future__ import annotations

import numpy as np

from distill.labels.schema import Labels
from distill.teachers.base import TeacherInfo, check_batch, config_digest
from distill.teachers.opencv import _check_device
from distill.teachers.opencv_flow import FlowConfig, flow_with_check


class OpenCVFlowTeacher:
    """DIS flow with FB validity and confidence. ``predict`` takes N×H×W×3 uint8 RGB batches, returns N Labels."""

    name = "opencv-flow"
    version = "1.0"
    components = ("flow",)

    def __init__(self, config: FlowConfig | None = None, device: str = "cpu") -> None:
        self.config = config if config is not None else FlowConfig()
        self.device = _check_device(device)

    @classmethod
    def describe(cls) -> TeacherInfo:
        """What ``distill teachers list`` shows."""
        return cls().info()

    def info(self) -> TeacherInfo:
        return TeacherInfo(self.name, self.version, self.components, ("valid", "confidence"), 0, True, True, None,
                           self.device)

    def config_hash(self) -> str:
        return config_digest(self.config)

    def to(self, device: str) -> OpenCVFlowTeacher:
        self.device = _check_device(device)
        return self

    def predict(self, l1: np.ndarray, r1: np.ndarray, l2: np.ndarray, r2: np.ndarray) -> list[Labels]:
        """Label a batch: F1 of (L1[i], L2[i]); each input N×H×W×3 uint8 RGB."""
        n, _, _ = check_batch(l1, r1, l2, r2)
        out = []
        for i in range(n):
            flow, valid, conf = flow_with_check(l1[i], l2[i], self.config)
            out.append(Labels(flow=np.where(valid[..., None], flow, 0.0).astype(np.float32), valid={"flow": valid},
                              confidence={"flow": conf}).validate(self.name))
        return out
