"""netdef teachers (random weights, small inputs): the random-weights guard, Labels contract, batch invariance
and determinism."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from distill.labels.errors import ConfigError
from distill.teachers.registry import get_teacher
from tests.conftest import FULL

torch.set_num_threads(1)


def _batch(n: int, h: int = 64, w: int = 128, seed: int = 0):
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 256, (n, h, w + 8, 3), dtype=np.uint8)
    # a textured scene shifted by 4 px between left and right, 2 px between t and t+1
    return base[:, :, 4 : w + 4], base[:, :, 0:w], base[:, :, 2 : w + 2], base[:, :, 0:w]


@pytest.fixture(scope="module")
def dispnet():
    return get_teacher("netdef-dispnet-css", allow_random=True)


def test_refuses_random_weights_unless_allowed(monkeypatch):
    monkeypatch.delenv("DISTILL_NETDEF_WEIGHTS", raising=False)
    t = get_teacher("netdef-occ-fill")
    assert not t.info().weights_loaded and t.info().parameters == 38_760_621
    with pytest.raises(ConfigError, match="weights not loaded"):
        t._guard()
    with pytest.raises(ConfigError, match="netdef-sceneflow"):
        t.predict(*_batch(1))


def test_batch_invariance_and_determinism(dispnet):
    l1, r1, l2, r2 = _batch(4, 64, 64)
    batch = dispnet.predict(l1, r1, l2, r2)
    again = dispnet.predict(l1[:1], r1[:1], l2[:1], r2[:1])[0]
    if FULL:  # determinism of a whole batch (batch 1 is checked below in every form)
        np.testing.assert_array_equal(batch[0].d1, dispnet.predict(l1, r1, l2, r2)[0].d1)
    for i in range(4):
        single = dispnet.predict(l1[i : i + 1], r1[i : i + 1], l2[i : i + 1], r2[i : i + 1])[0]
        single.validate()
        np.testing.assert_allclose(batch[i].d1, single.d1, rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(batch[i].extras["occlusion_d1"], single.extras["occlusion_d1"], atol=1e-5)
        if i == 0:  # determinism: the same call twice gives the same bits
            np.testing.assert_array_equal(single.d1, again.d1)
    assert batch[0].d1.shape == (64, 64) and batch[0].components() == ("d1",)
    assert not np.allclose(batch[0].d1, batch[1].d1)  # different inputs, different labels


def test_same_seed_same_weights(dispnet):
    other = get_teacher("netdef-dispnet-css", allow_random=True)
    assert other.config_hash() == dispnet.config_hash()
    a = dict(other.model.named_parameters())["net1.features.conv1.weight"]
    b = dict(dispnet.model.named_parameters())["net1.features.conv1.weight"]
    assert torch.equal(a, b)


def test_sceneflow_ensemble_labels():
    t = get_teacher("netdef-sceneflow", allow_random=True)
    assert t.info().parameters == 116_058_783 + 117_010_618 + 38_760_621
    l1, r1, l2, r2 = _batch(1, 64, 64, seed=3)
    labels = t.predict(l1, r1, l2, r2)
    assert len(labels) == 1
    for lab in labels:
        lab.validate()
        assert lab.components() == ("d1", "d2", "flow") and lab.flow.shape == (64, 64, 2)
        assert (lab.d2 >= 0).all() and set(lab.extras) >= {"occlusion_d1", "occlusion_flow"}
    # D1 of the ensemble is exactly the DispNet-CSS teacher's D1
    alone = t.disp.predict(l1, r1, l2, r2)
    np.testing.assert_allclose(labels[0].d1, alone[0].d1, rtol=1e-4, atol=1e-5)
    with pytest.raises(ConfigError, match="DIR"):
        get_teacher("netdef-sceneflow", weights=__file__)
