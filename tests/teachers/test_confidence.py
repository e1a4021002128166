"""The confidence contract: on a rendered synthetic pair every teacher's confidence ranks its wrong pixels low."""

from __future__ import annotations

import numpy as np
import pytest

from distill.labels.schema import Labels
from distill.teachers.registry import get_teacher
from tests.teachers._synth import gt_error, spearman, synth_pair

# (teacher, options): Spearman ρ(confidence, |label − GT|) over the pixels with GT, measured on synth_pair():
#   opencv        d1 −0.38  d2 −0.77  flow −0.72      opencv-raw   d1 −0.34  d2 −0.70  flow −0.72
#   opencv-flow   flow −0.72                          flow-stereo  d1 −0.62  d2 −0.82  flow −0.72
CASES = [("opencv", {}), ("opencv-raw", {}), ("opencv-flow", {}), ("flow-stereo", {}),
         ("compose", {"d1": "flow-stereo", "flow": "opencv-flow"})]


@pytest.mark.parametrize(("name", "options"), CASES, ids=[c[0] for c in CASES])
def test_confidence_is_low_on_wrong_pixels(name, options):
    imgs, gt = synth_pair()
    lab = get_teacher(name, **options).predict(*imgs)[0]
    for c in lab.components():
        conf = lab.confidence[c]
        assert conf.dtype == np.float32 and 0 <= conf.min() and conf.max() <= 1, c
        assert not conf[~lab.valid[c]].any(), c  # 0 where invalid
        err, has = gt_error(lab, gt, c)
        rho, n = spearman(conf[has], err[has]), int(has.sum())
        t = rho * np.sqrt((n - 2) / (1 - rho**2))  # Student's t of ρ: |t| > 10 is far beyond any usual level
        assert rho < -0.2 and t < -10, (c, rho)


def test_a_component_without_confidence_is_trusted_where_valid():
    """GT and the student store no confidence: theirs is 1 where valid, 0 elsewhere."""
    valid = np.array([[True, False]])
    lab = Labels(d1=np.ones((1, 2), np.float32), valid={"d1": valid})
    assert np.array_equal(lab.confidence_of("d1"), np.float32([[1, 0]]))
    stored = Labels(d1=lab.d1, valid=lab.valid, confidence={"d1": np.float32([[0.5, 0]])})
    assert np.array_equal(stored.confidence_of("d1"), np.float32([[0.5, 0]]))
