"""DetTeacher (tests/teachers/_teacher.py) with an optional per-batch delay, so that kill drills have a window.

The delay comes from DISTILL_TEST_TEACHER_DELAY (seconds) rather than a teacher option, so that it does not
enter the config hash: a slowed run and a fast resume label with the same configuration.
"""

from __future__ import annotations

import os
import time

import numpy as np

from tests.teachers._teacher import DetTeacher


class SlowDetTeacher(DetTeacher):
    """DetTeacher that sleeps DISTILL_TEST_TEACHER_DELAY seconds per batch; with DISTILL_TEST_TEACHER_MARK=DIR it
    first creates ``DIR/<pid>-<n>`` (its n-th batch in this process), so a drill knows which worker is labelling."""

    calls = 0

    def predict(self, l1, r1, l2, r2):
        mark = os.environ.get("DISTILL_TEST_TEACHER_MARK")
        if mark:
            SlowDetTeacher.calls += 1
            open(os.path.join(mark, f"{os.getpid()}-{SlowDetTeacher.calls}"), "w").close()
        time.sleep(float(os.environ.get("DISTILL_TEST_TEACHER_DELAY", "0")))
        return super().predict(l1, r1, l2, r2)


class NaNTeacher(DetTeacher):
    """Puts NaN (samples of sequence-even images) or inf into d1 on valid pixels: must be refused per sample."""

    name = "nan"

    def predict(self, l1, r1, l2, r2):
        out = super().predict(l1, r1, l2, r2)
        for i, lab in enumerate(out):
            bad = np.nan if int(l1[i, 1, 1, 0]) % 2 else np.inf
            lab.d1[lab.valid["d1"]] = bad
        return out


class CPUOnlyTeacher(DetTeacher):
    """Runs on the CPU whatever device it is given (as the OpenCV teacher does): rows must record cpu."""

    def __init__(self, device: str = "cpu", **kw: object) -> None:
        super().__init__("cpu", **kw)

    def to(self, device: str) -> CPUOnlyTeacher:
        return self
