"""The OpenCV teacher on synthetic pairs with known shifts: values, units, validity, batch invariance."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import replace

import cv2
import numpy as np
import pytest

from distill.labels.errors import ConfigError
from distill.teachers.base import Teacher, config_digest
from distill.teachers.opencv import OpenCVConfig, OpenCVTeacher
from distill.teachers.opencv_flow import FlowConfig
from distill.teachers.opencv_stereo import StereoConfig, lr_check
from distill.teachers.registry import describe_teacher, get_teacher
from distill.teachers.warp import backward_warp

H, W = 96, 224
M = 24  # margin of the big texture around the crops


def _texture(seed: int, h: int = H + 2 * M, w: int = W + 2 * M) -> np.ndarray:
    """A smooth-ish random RGB texture (noise blurred at two scales), uint8."""
    rng = np.random.default_rng(seed)
    fine = cv2.GaussianBlur(rng.uniform(0, 255, (h, w, 3)).astype(np.float32), (0, 0), 1.0)
    coarse = cv2.resize(rng.uniform(0, 255, (h // 8, w // 8, 3)).astype(np.float32), (w, h))
    return np.clip(0.6 * fine + 0.4 * coarse, 0, 255).astype(np.uint8)


def _crop(big: np.ndarray, dx: int, dy: int) -> np.ndarray:
    return np.ascontiguousarray(big[M + dy : M + dy + H, M + dx : M + dx + W])


def _sample(seed: int, d1: int, u: int, v: int, d2: int) -> tuple[np.ndarray, ...]:
    """L1, R1, L2, R2 of a fronto-parallel textured plane: disparity d1 at t, d2 at t+1, flow (u, v)."""
    big = _texture(seed)
    l1 = _crop(big, 0, 0)
    r1 = _crop(big, d1, 0)  # R1(x) = L1(x + d1)  ⇔  L1(x) = R1(x − d1): disparity +d1
    l2 = _crop(big, -u, -v)  # L2(x) = L1(x − f)   ⇔  L1(x) = L2(x + f): flow +f
    r2 = _crop(big, -u + d2, -v)  # R2(x) = L2(x + d2): disparity d2 in L2, read on the L1 grid through f
    return l1, r1, l2, r2


def _batch(samples: list[tuple[np.ndarray, ...]]) -> tuple[np.ndarray, ...]:
    return tuple(np.stack([s[i] for s in samples]) for i in range(4))


@pytest.fixture(scope="module")
def teacher() -> OpenCVTeacher:
    return OpenCVTeacher()


@pytest.fixture(scope="module")
def shifted(teacher):
    l1, r1, l2, r2 = _sample(0, d1=7, u=3, v=-2, d2=9)
    return teacher.predict(l1[None], r1[None], l2[None], r2[None])[0]


def test_known_shift_values_and_units(shifted):
    lab = shifted.validate("synthetic")
    for name, truth in (("d1", 7.0), ("d2", 9.0)):
        vals = lab.get(name)[lab.valid[name]]
        assert lab.valid[name].mean() > 0.5, name
        assert abs(np.median(vals) - truth) < 0.25, (name, np.median(vals))
        assert np.mean(np.abs(vals - truth) < 1.0) > 0.9, name
    flow = lab.flow[lab.valid["flow"]]
    assert lab.valid["flow"].mean() > 0.5
    assert np.allclose(np.median(flow, axis=0), [3.0, -2.0], atol=0.25)
    assert np.mean(np.linalg.norm(flow - [3.0, -2.0], axis=-1) < 1.0) > 0.9


def test_nan_free_and_confidence_contract(shifted):
    for c in ("d1", "d2", "flow"):
        arr = shifted.get(c)
        assert arr.dtype == np.float32 and np.isfinite(arr).all()
        conf, valid = shifted.confidence[c], shifted.valid[c]
        assert conf.dtype == np.float32 and conf.min() >= 0 and conf.max() <= 1
        assert (conf[~valid] == 0).all() and (arr[~valid] == 0).all()
        assert np.median(conf[valid]) > 0.5  # a perfect synthetic pair is confidently matched
    assert (shifted.d1 >= 0).all() and (shifted.d2 >= 0).all()


def test_flow_left_border_is_invalid_when_it_leaves_the_frame(shifted):
    # u = +3 → the last 3 columns of L1 land outside L2; v = −2 → the top 2 rows too.
    assert not shifted.valid["flow"][:, -3:].any()
    assert not shifted.valid["flow"][:2].any()
    assert not shifted.valid["d2"][:, -3:].any()


def test_batch_of_four_equals_four_single_calls_and_is_deterministic(teacher):
    samples = [_sample(s, d1=4 + s, u=s - 1, v=1, d2=5 + s) for s in range(4)]
    batched = teacher.predict(*_batch(samples))
    again = teacher.predict(*_batch(samples))
    assert len(batched) == 4
    for i, s in enumerate(samples):
        single = teacher.predict(*(a[None] for a in s))[0]
        triples = zip(batched[i].arrays().items(), single.arrays().items(), again[i].arrays().items(), strict=True)
        for a, b, c in triples:
            assert a[0] == b[0] == c[0]
            np.testing.assert_array_equal(a[1], b[1], err_msg=f"sample {i} {a[0]} batch≠single")
            np.testing.assert_array_equal(a[1], c[1], err_msg=f"sample {i} {a[0]} not deterministic")


def test_occluded_strip_is_marked_invalid_by_lr_check():
    # Left view: a strip of 10 px whose right-view match says something else (an occlusion).
    d_left = np.full((4, 60), 5.0, np.float32)
    d_left[:, 30:40] = 12.0
    d_right = np.full((4, 60), 5.0, np.float32)
    has = np.ones((4, 60), bool)
    valid, conf = lr_check(d_left, has, d_right, has, 1.0)
    assert valid[:, 10:30].all() and not valid[:, 30:40].any()
    assert not valid[:, :5].any()  # x − d < 0: no match in the right view
    assert (conf[:, 10:30] == 1.0).all() and (conf[~valid] == 0).all()


def test_backward_warp_integer_shift_and_valid_weights():
    rng = np.random.default_rng(1)
    img = rng.uniform(0, 10, (8, 12)).astype(np.float32)
    flow = np.zeros((8, 12, 2), np.float32)
    flow[..., 0] = 2.0
    out, ok = backward_warp(img, flow)
    np.testing.assert_allclose(out[:, :-2], img[:, 2:], rtol=0, atol=1e-5)
    assert ok[:, :-2].all() and not ok[:, -2:].any() and (out[:, -2:] == 0).all()
    src_valid = np.ones((8, 12), bool)
    src_valid[:, 5] = False
    quarter = flow.copy()
    quarter[..., 0] = 0.25  # x = 4 reads 4.25: ¾ from column 4 (valid), ¼ from column 5 (invalid)
    out, ok = backward_warp(img, quarter, valid=src_valid, min_weight=0.6)
    np.testing.assert_allclose(out[:, 4], img[:, 4], atol=1e-5)  # renormalised: only column 4 counts
    assert ok[:, 4].all() and not ok[:, 5].any()  # x = 5 reads 5.25: only ¼ of the weight is valid
    np.testing.assert_allclose(out[:, 0], 0.75 * img[:, 0] + 0.25 * img[:, 1], atol=1e-5)


def test_config_hash_info_device_and_registry():
    t = get_teacher("opencv")
    assert isinstance(t, Teacher)
    assert t.config_hash() == config_digest(OpenCVConfig()) == OpenCVTeacher().config_hash()
    other = OpenCVConfig(stereo=replace(StereoConfig(), block_size=9), flow=FlowConfig(preset="fast"))
    assert OpenCVTeacher(other).config_hash() != t.config_hash()
    info = t.info()
    assert info.parameters == 0 and info.components == ("d1", "d2", "flow") and info.device == "cpu"
    assert describe_teacher("opencv") == info
    with pytest.warns(UserWarning, match="CPU only"):
        assert t.to("cuda").device == "cpu"
    with pytest.raises(ConfigError, match="unknown device"):
        OpenCVTeacher(device="tpu")
    with pytest.raises(ValueError, match="multiple of 16"):
        StereoConfig(num_disparities=100)


def test_bad_batches_are_refused(teacher):
    l1, r1, l2, r2 = (a[None] for a in _sample(0, 4, 1, 1, 4))
    with pytest.raises(ValueError, match="differ in shape"):
        teacher.predict(l1, r1[:, :-1], l2, r2)
    with pytest.raises(ValueError, match="uint8"):
        teacher.predict(l1.astype(np.float32), r1, l2, r2)


def test_describe_does_not_import_torch():
    code = (
        "import sys; from distill.teachers.registry import describe_teacher; "
        "i = describe_teacher('opencv'); assert i.parameters == 0; print('torch' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
