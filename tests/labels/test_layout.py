"""Shard layout v2: exact predictors, folded and packed masks, partial reads, old shards refused, smaller files."""

from __future__ import annotations

import json

import h5py
import numpy as np
import pytest

from distill.labels.codec import PREDICTORS, Filters, predict, unpredict
from distill.labels.errors import DataError
from distill.labels.gt import read_gt_labels
from distill.labels.layout import encode_labels
from distill.labels.schema import Labels
from distill.labels.shard import ShardEntry, open_shard, read_labels, verify_shard, write_shard

V1_LIKE = Filters("zstd", 3, predictor="none", pack_masks=False)


@pytest.mark.parametrize("mode", PREDICTORS)
def test_predictors_are_exact_inverses_with_wraparound(mode):
    rng = np.random.default_rng(7)
    cases = [rng.integers(0, 65536, (2, 31, 45), dtype=np.uint16),  # worst case: every residual wraps
             np.array([[0, 65535, 0], [65535, 0, 65535]], np.uint16), np.full((1, 9), 65535, np.uint16),
             np.zeros((6, 1), np.uint16),
             # row counts around the blocked integration's block sizes (sqrt(H) blocks plus a tail)
             *(rng.integers(0, 65536, shape, dtype=np.uint16) for shape in ((375, 40, 2), (17, 5), (100, 3), (3, 7)))]
    for a in cases:
        r = predict(a, mode)
        assert r.dtype == np.uint16 and r.shape == a.shape
        assert np.array_equal(unpredict(r.copy(), mode), a)
    ramp = (np.arange(5, dtype=np.uint16)[:, None] * 10 + np.arange(4, dtype=np.uint16) * 3)
    r = predict(ramp, mode)
    if mode == "up":  # a - up = +10 below the first row, plus the bias 128; the first row as is
        assert (r[1:] == 138).all() and np.array_equal(r[0], ramp[0])
    elif mode == "grad-zigzag":  # a plane is predicted exactly: zero residuals off the first row and column
        assert (r[1:, 1:] == 0).all()


def _smooth_labels(h: int = 48, w: int = 83, seed: int = 0) -> Labels:
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    d1 = (20 + 0.3 * xx + 0.1 * yy + rng.normal(0, 0.05, (h, w))).astype(np.float32)
    d2 = d1 + 0.5
    flow = np.stack([0.2 * xx - 3, 0.05 * yy + 1], -1).astype(np.float32)
    valid = {"d1": rng.random((h, w)) > 0.2, "d2": np.ones((h, w), bool), "flow": rng.random((h, w)) > 0.1}
    conf = {"d1": rng.random((h, w)).astype(np.float32), "flow": rng.random((h, w)).astype(np.float32)}
    extras = {"noc_d1": valid["d1"] & (xx > 10), "obj_map": (xx > 40).astype(np.uint8)}
    return Labels(d1=d1, d2=d2.astype(np.float32), flow=flow, valid=valid, confidence=conf, extras=extras)


def test_disparity_mask_folded_only_when_exact_and_bool_masks_packed():
    lab = _smooth_labels()
    stored = {s.name: s for s in encode_labels(lab, Filters())[0]}
    assert "valid_d1" not in stored and stored["d1"].meta["valid"] == "nonzero"  # KITTI's rule: 0 = invalid
    assert stored["flow"].data.shape == (48, 83, 2) and "valid" not in stored["flow"].meta
    assert stored["valid_flow"].data.shape == (48, 11) and stored["valid_flow"].meta["bits"] == 83
    assert stored["extra_noc_d1"].data.dtype == np.uint8 and stored["extra_noc_d1"].data.shape == (48, 11)
    # a valid disparity of 0 px cannot be told from "invalid" by value: the mask must then be stored
    d1 = lab.d1.copy()
    d1[3, 4] = 0.0
    lab0 = Labels(d1=d1, d2=lab.d2, flow=lab.flow, valid={**lab.valid, "d1": np.ones_like(lab.valid["d1"])})
    stored0 = {s.name: s for s in encode_labels(lab0, Filters())[0]}
    assert "valid_d1" in stored0 and "valid" not in stored0["d1"].meta


@pytest.mark.parametrize("filters", [Filters(), Filters("zstd", 3, predictor="grad-zigzag"), V1_LIKE,
                                     Filters("blosc2-lz4", 5)], ids=lambda f: f.name)
def test_round_trip_every_layout_and_zero_disparity_kept_valid(filters, tmp_path):
    lab = _smooth_labels()
    d1 = lab.d1.copy()
    d1[0, 0], d1[1, 2] = 0.0, 1e-4  # valid pixels below 1/512 px: stored 0, so the mask is kept
    valid = {**lab.valid, "d1": lab.valid["d1"].copy()}
    valid["d1"][0, 0] = valid["d1"][1, 2] = True
    labs = [lab, Labels(d1=d1, d2=lab.d2, flow=lab.flow, valid=valid, confidence=lab.confidence)]
    write_shard(tmp_path / "s.h5", [ShardEntry(f"i{k}", x) for k, x in enumerate(labs)], filters)
    assert verify_shard(tmp_path / "s.h5") == (["i0", "i1"], [])
    with open_shard(tmp_path / "s.h5") as f:
        for k, ref in enumerate(labs):
            back = read_labels(f, k, f"i{k}")
            for c in ("d1", "d2", "flow"):
                v = ref.valid[c]
                assert np.array_equal(back.valid[c], v), c
                err = np.abs(back.get(c) - ref.get(c))[v].max()
                assert err <= (1 / 128 if c == "flow" else 1 / 512) + 1e-5, c
            assert back.flow.shape == (48, 83, 2) and back.flow.flags.c_contiguous
            assert back.d1[0, 0] == 0.0 if k else True
            assert set(back.confidence) == set(ref.confidence)
            for name, x in ref.extras.items():
                assert back.extras[name].dtype == x.dtype and np.array_equal(back.extras[name], x)


def test_partial_reads_touch_only_what_is_asked(tmp_path):
    write_shard(tmp_path / "s.h5", [ShardEntry("a", _smooth_labels())])
    with open_shard(tmp_path / "s.h5") as f:
        full = read_labels(f, 0)
        only = read_labels(f, 0, components=("flow",), confidence=False, extras=False)
        assert only.components() == ("flow",) and set(only.valid) == {"flow"}
        assert not only.confidence and not only.extras
        assert np.array_equal(only.flow, full.flow) and np.array_equal(only.valid["flow"], full.valid["flow"])
        d1 = read_labels(f, 0, components=["d1"])
        assert d1.components() == ("d1",) and set(d1.confidence) == {"d1"} and set(d1.extras) == {"noc_d1", "obj_map"}
        with pytest.raises(KeyError, match="unknown components"):
            read_labels(f, 0, components=("disp",))


def test_other_shard_versions_and_damaged_tables_are_refused(tmp_path):
    p = tmp_path / "s.h5"
    write_shard(p, [ShardEntry("a", _smooth_labels())])
    with h5py.File(p, "r+") as f:
        f.attrs["shard_version"] = 1
    with pytest.raises(DataError, match="shard format version 1 is not 2") as e:
        open_shard(p)
    assert e.value.path == p
    with h5py.File(p, "r+") as f:
        f.attrs["shard_version"] = 2
        meta = json.loads(f["s/0"].attrs["arrays"])
        meta["d1"]["shape"] = [3, 3]
        f["s/0"].attrs["arrays"] = json.dumps(meta)
    with open_shard(p) as f, pytest.raises(DataError, match="array table"):
        read_labels(f, 0)


def test_new_layout_is_smaller_than_v1_on_smooth_maps(tmp_path):
    """The point of the predictor and the packed masks: measured on a smooth scene, not assumed."""
    yy, xx = np.mgrid[0:96, 0:160].astype(np.float32)
    rng = np.random.default_rng(3)
    labs = []
    for s in range(2):
        d1 = (30 + 0.21 * xx + (0.13 + s) * yy + rng.normal(0, 0.004, xx.shape)).astype(np.float32)
        flow = np.stack([0.37 * xx - 11, 0.05 * yy + s], -1).astype(np.float32)
        valid = {"d1": (xx + yy) > 20, "d2": np.ones(xx.shape, bool), "flow": xx < 150}
        conf = {"d1": (xx / 160).astype(np.float32)}
        labs.append(Labels(d1=d1, d2=d1 * 0.9, flow=flow, valid=valid, confidence=conf))
    new = write_shard(tmp_path / "new.h5", [ShardEntry(f"{k}", x) for k, x in enumerate(labs)])
    old = write_shard(tmp_path / "old.h5", [ShardEntry(f"{k}", x) for k, x in enumerate(labs)], V1_LIKE)
    assert new.bytes < 0.7 * old.bytes, (new.bytes, old.bytes)


def test_kitti_gt_is_bit_exact_and_needs_no_disparity_masks(kitti_a, tmp_path):
    folders = ("disp_occ_0", "disp_occ_1", "flow_occ", "disp_noc_0", "disp_noc_1", "flow_noc", "obj_map")
    gt = read_gt_labels({k: p for k in folders if (p := kitti_a / "training" / k / "000003_10.png").is_file()})
    assert set(gt.extras) >= {"noc_d1", "noc_d2", "noc_flow"}
    write_shard(tmp_path / "gt.h5", [ShardEntry("g", gt)])
    with open_shard(tmp_path / "gt.h5") as f:
        assert "valid_d1" not in f["s/0"] and "valid_d2" not in f["s/0"]  # folded: KITTI's 0 = invalid is exact
        back = read_labels(f, 0)
    for c in ("d1", "d2"):
        assert np.array_equal(back.get(c), gt.get(c)) and np.array_equal(back.valid[c], gt.valid[c])
    fv = gt.valid["flow"]
    assert np.array_equal(back.flow[fv], gt.flow[fv]) and np.array_equal(back.valid["flow"], fv)
    for name, x in gt.extras.items():
        assert np.array_equal(back.extras[name], x), name
