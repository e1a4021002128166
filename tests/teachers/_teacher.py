"""A small deterministic Teacher for generate tests: labels are functions of the images, cheap to compute.

``FAIL_MARK``: a sample whose L1 top-left pixel equals (13, 13, 13) makes predict raise, to test failures.
"""

from __future__ import annotations

import numpy as np

from distill.labels.schema import Labels
from distill.teachers.base import TeacherInfo, check_batch, config_digest

FAIL_MARK = (13, 13, 13)


class DetTeacher:
    name = "det"
    version = "1"
    components = ("d1", "d2", "flow")

    def __init__(self, device: str = "cpu", scale: str = "1.0", **_: object) -> None:
        self.device = device
        self.scale = float(scale)

    def info(self) -> TeacherInfo:
        return TeacherInfo(self.name, self.version, self.components, ("valid", "confidence"), 0, True, True, None,
                           self.device)

    def config_hash(self) -> str:
        return config_digest({"scale": self.scale})

    def to(self, device: str) -> DetTeacher:
        self.device = device
        return self

    def predict(self, l1, r1, l2, r2) -> list[Labels]:
        n, h, w = check_batch(l1, r1, l2, r2)
        out = []
        for i in range(n):
            if tuple(l1[i, 0, 0]) == FAIL_MARK:
                raise RuntimeError("deterministic failure on the marked sample")
            a = l1[i].astype(np.float32).mean(-1)
            b = r2[i].astype(np.float32).mean(-1)
            d1 = (a * 0.37 * self.scale + 0.123).astype(np.float32)
            d2 = (b * 0.21 + 1.5).astype(np.float32)
            flow = np.stack([a * 0.5 - 40.3, b * -0.25 + 7.77], -1).astype(np.float32)
            valid = {"d1": a > 20, "d2": b > 10, "flow": (a + b) > 30}
            conf = {"d1": (a / 255).astype(np.float32)}
            out.append(Labels(d1=d1, d2=d2, flow=flow, valid=valid, confidence=conf))
        return out
