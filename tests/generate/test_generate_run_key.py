"""Run keys decide which rows `distill generate` counts as done, so they must not change for label sets already
written: the keys below are those such label sets hold (the gt source, opencv, the Table 2 teacher)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import pytest

from distill.generate.plan import GenerateConfig
from distill.generate.run import provenance

OPENCV_CONFIG_HASH = "1e51eb742dab49a44e1a99115cae3e1b71d946afbbb16baad9e85b9b1bf1fc42"


def _prov(teacher: str, store_images: bool = False):
    return provenance(GenerateConfig(root=Path("."), split="training", teacher=teacher, out=Path("labels"),
                                     store_images=store_images))


@pytest.mark.parametrize(("store_images", "key"), [(False, "a8afe1a673c08038"), (True, "547525cb396a11fd")])
def test_gt_run_key_is_pinned(store_images, key):
    p = _prov("gt", store_images)
    assert (p.source, p.teacher, p.teacher_version, p.weights_sha256, p.config_hash) == ("gt", "gt", "kitti-png-1",
                                                                                         None, "")
    assert p.run_key == key


@pytest.mark.parametrize(("teacher", "source", "suffix", "key"), [
    ("opencv", "opencv", "", "93acc4b81b396dcb"),
    ("distill.reproduce.teacher:RawOpenCVTeacher", "opencv-raw", "-raw1", "70dcff550f57cbbb"),
])
def test_teacher_run_keys_are_pinned(teacher, source, suffix, key):
    p = _prov(teacher)
    assert (p.source, p.teacher, p.config_hash) == (source, teacher, OPENCV_CONFIG_HASH)
    assert p.teacher_version == f"1.0+cv{cv2.__version__}{suffix}"  # the OpenCV build is part of the version
    assert replace(p, teacher_version=f"1.0+cv5.1.0{suffix}").run_key == key  # keys computed with OpenCV 5.1.0
