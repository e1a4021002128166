"""flow-stereo: exact against an oracle flow teacher (sign, validity, D2 on the L1 grid), and against synthetic GT."""

from __future__ import annotations

import numpy as np
import pytest

from distill.labels.errors import ConfigError
from distill.labels.schema import Labels
from distill.teachers.base import Teacher, TeacherInfo, check_batch
from distill.teachers.flow_stereo import FlowStereoTeacher
from distill.teachers.registry import get_teacher
from tests.teachers._synth import gt_error, spearman, synth_pair
from tests.teachers.test_opencv import H, W, _batch, _sample

ORACLE = "tests.teachers.test_flow_stereo:ShiftOracle"
SHIFTS = range(-12, 13)


class ShiftOracle:
    """A flow "teacher" for images that differ by one global integer shift: F(a → b) = the shift (u, v) with
    a(x) = b(x + u, y + v) exactly, found by search; valid where x + F stays in the frame; no confidence."""

    name, version, components, device = "shift-oracle", "1", ("flow",), "cpu"

    def __init__(self, device: str = "cpu") -> None:
        pass

    def info(self) -> TeacherInfo:
        return TeacherInfo(self.name, self.version, self.components, ("valid",), 0, True, True, None, "cpu")

    def config_hash(self) -> str:
        return ""

    def to(self, device: str) -> ShiftOracle:
        return self

    @staticmethod
    def shift(a: np.ndarray, b: np.ndarray) -> tuple[int, int]:
        m = 12
        core = a[m:-m, m:-m].astype(np.int32)
        cost = {(u, v): np.abs(core - b[m + v:H - m + v, m + u:W - m + u]).mean() for u in SHIFTS for v in SHIFTS}
        return min(cost, key=cost.get)

    def predict(self, l1, r1, l2, r2) -> list[Labels]:
        n, h, w = check_batch(l1, r1, l2, r2)
        out = []
        for i in range(n):
            u, v = self.shift(l1[i], l2[i])
            ys, xs = np.mgrid[0:h, 0:w]
            valid = (xs + u >= 0) & (xs + u <= w - 1) & (ys + v >= 0) & (ys + v <= h - 1)
            flow = np.zeros((h, w, 2), np.float32) + np.float32([u, v])
            out.append(Labels(flow=np.where(valid[..., None], flow, 0).astype(np.float32), valid={"flow": valid}))
        return out


@pytest.fixture(scope="module")
def oracle_labels():
    t = get_teacher("flow-stereo", flow=ORACLE)
    samples = [_sample(0, d1=7, u=3, v=-2, d2=9), _sample(1, d1=4, u=-5, v=1, d2=2)]
    return t.predict(*_batch(samples)), [(7, 3, -2, 9), (4, -5, 1, 2)]


def test_oracle_flow_gives_exact_disparities_validity_and_confidence(oracle_labels):
    got, truths = oracle_labels
    ys, xs = np.mgrid[0:H, 0:W]
    for lab, (d1, u, v, d2) in zip(got, truths, strict=True):
        assert isinstance(get_teacher("flow-stereo", flow=ORACLE), Teacher)
        inside_f = (xs + u >= 0) & (xs + u <= W - 1) & (ys + v >= 0) & (ys + v <= H - 1)
        want = {"d1": xs >= d1,  # the right view holds x − d1 only for x ≥ d1
                "d2": inside_f & (xs + u >= d2),  # D2 read in L2 at x + F1, where L2's own x ≥ d2
                "flow": inside_f}
        for c, mask in want.items():
            assert np.array_equal(lab.valid[c], mask), c
            assert np.array_equal(lab.confidence[c], mask.astype(np.float32)), c  # v = 0, LR agree: 1
        assert np.array_equal(lab.d1, np.where(want["d1"], d1, 0).astype(np.float32))
        assert np.array_equal(lab.d2, np.where(want["d2"], d2, 0).astype(np.float32))
        assert np.array_equal(lab.flow[want["flow"]], np.broadcast_to(np.float32([u, v]), (want["flow"].sum(), 2)))


def test_swapped_pair_has_negative_disparity_and_is_invalid():
    l1, r1, l2, r2 = _sample(0, d1=7, u=3, v=-2, d2=9)
    lab = get_teacher("flow-stereo", flow=ORACLE).predict(*_batch([(r1, l1, r2, l2)]))[0]
    assert not lab.valid["d1"].any() and not lab.valid["d2"].any()
    assert lab.confidence["d1"].max() == 0.0


def test_vertical_flow_lowers_confidence_and_beyond_v_max_invalidates():
    t = FlowStereoTeacher(flow=ORACLE, v_max=2.0)
    h, w = 8, 16
    fwd = Labels(flow=np.stack([np.full((h, w), -3.0), np.full((h, w), 1.0)], -1).astype(np.float32),
                 valid={"flow": np.ones((h, w), bool)})
    bwd = Labels(flow=np.stack([np.full((h, w), 3.0), np.zeros((h, w))], -1).astype(np.float32),
                 valid={"flow": np.ones((h, w), bool)})
    d, valid, conf = t.stereo(fwd, bwd)
    assert np.allclose(conf[valid], np.exp(-0.5 * 0.25)) and valid[:, 3:].all() and not valid[:, :3].any()
    far = Labels(flow=fwd.flow * np.float32([1, 3]), valid=fwd.valid)
    assert not t.stereo(far, bwd)[1].any()  # |v| = 3 > v_max


def test_options_config_hash_and_refusals():
    a, b = get_teacher("flow-stereo"), get_teacher("flow-stereo", lr_max_diff="2")
    assert a.config_hash() != b.config_hash() and a.info().version.startswith("1.0+opencv-flow@")
    with pytest.raises(ConfigError, match="not a teacher that predicts flow"):
        get_teacher("flow-stereo", flow="gt")
    with pytest.raises(ConfigError):
        get_teacher("flow-stereo", v_max="0")


def test_synthetic_pair_d1_error_and_confidence_rank_wrong_pixels_low():
    imgs, gt = synth_pair()
    lab = get_teacher("flow-stereo").predict(*imgs)[0]
    err, has = gt_error(lab, gt, "d1")
    v = lab.valid["d1"] & has
    assert v[has].mean() > 0.8 and err[v].mean() < 0.7  # measured 0.41 px over 91 % of the GT pixels
    for c in lab.components():
        err, has = gt_error(lab, gt, c)
        assert spearman(lab.confidence[c][has], err[has]) < -0.2, c  # measured −0.62 / −0.82 / −0.72
