"""``opencv-raw`` (the Table 2 proxies): the opencv teacher's estimates, its checks kept as extras."""

from __future__ import annotations

import cv2
import numpy as np

from distill.teachers.opencv import OpenCVTeacher
from distill.teachers.opencv_raw import RawOpenCVTeacher


def test_raw_teacher_keeps_dense_values_and_the_default_checks_as_extras():
    rng = np.random.default_rng(0)
    tex = cv2.GaussianBlur((rng.random((64, 200, 3)) * 255).astype(np.uint8), (3, 3), 0)
    l1, r1 = tex[:, 8:168], tex[:, 14:174]  # L(x) = R(x - 6): disparity 6 px
    l2, r2 = tex[:, 10:170], tex[:, 16:176]  # the scene moved 2 px left, same disparity
    batch = [x[None].copy() for x in (l1, r1, l2, r2)]
    raw = RawOpenCVTeacher(num_disparities="32").predict(*batch)[0]
    ref = OpenCVTeacher(RawOpenCVTeacher(num_disparities=32).config).predict(*batch)[0]
    for c in ("d1", "d2", "flow"):
        np.testing.assert_array_equal(raw.extras[f"consistent_{c}"], ref.valid[c])
        assert raw.valid[c].sum() >= ref.valid[c].sum()  # raw labels are at least as dense
    ok = ref.valid["d1"]
    assert ok.mean() > 0.15
    np.testing.assert_allclose(raw.d1[ok], ref.d1[ok])
    np.testing.assert_allclose(np.median(raw.d1[ok]), 6.0, atol=0.5)
