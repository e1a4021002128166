"""Shard codec precision, shard round trips, checksums, manifest safety, the lock, LabelStore in a DataLoader."""

from __future__ import annotations

import json
import os

import h5py
import numpy as np
import pytest

from distill.labels.codec import U16_DISP, U16_FLOW, dequantize, max_error, quantize
from distill.labels.errors import DataError
from distill.labels.lock import LabelsLock, LockedError
from distill.labels.manifest import Manifest, inside
from distill.labels.schema import Labels
from distill.labels.shard import (
    ShardEntry,
    open_shard,
    read_images,
    read_labels,
    read_sample,
    verify_shard,
    write_shard,
)


def _labels(seed: int, h: int = 24, w: int = 40) -> Labels:
    rng = np.random.default_rng(seed)
    d1 = rng.uniform(0, 255, (h, w)).astype(np.float32)
    d2 = rng.uniform(0, 255, (h, w)).astype(np.float32)
    flow = rng.uniform(-511, 511, (h, w, 2)).astype(np.float32)
    valid = {c: rng.random((h, w)) > 0.3 for c in ("d1", "d2", "flow")}
    conf = {"d1": rng.random((h, w)).astype(np.float32)}
    extras = {"obj_map": rng.integers(0, 5, (h, w), dtype=np.uint8), "noc_d1": rng.random((h, w)) > 0.5}
    return Labels(d1=d1, d2=d2, flow=flow, valid=valid, confidence=conf, extras=extras)


def test_quantisation_holds_kitti_precision_and_counts_clipping():
    rng = np.random.default_rng(1)
    d = rng.uniform(0, 255.99, 10000).astype(np.float32)
    back = dequantize(quantize(d, U16_DISP)[0], U16_DISP)
    assert np.abs(back - d).max() <= max_error(U16_DISP) + 1e-5 == 1 / 512 + 1e-5
    f = rng.uniform(-512, 511.98, (5000, 2)).astype(np.float32)
    back = dequantize(quantize(f, U16_FLOW)[0], U16_FLOW)
    assert np.abs(back - f).max() <= 1 / 128 + 1e-5
    stored, clipped = quantize(np.array([300.0, 10.0, -1.0], np.float32), U16_DISP)
    assert clipped == 2 and stored.tolist() == [65535, 2560, 0]


def test_shard_round_trip_within_precision(tmp_path):
    labs = [_labels(i) for i in range(3)]
    imgs = {k: np.full((24, 40, 3), i, np.uint8) for i, k in enumerate(("l1", "r1", "l2", "r2"))}
    info = write_shard(tmp_path / "a.h5", [ShardEntry(f"id{i}", lab, imgs) for i, lab in enumerate(labs)])
    assert info.samples == 3 and info.bytes == (tmp_path / "a.h5").stat().st_size
    assert not list(tmp_path.glob("*.tmp-*"))
    with open_shard(tmp_path / "a.h5") as f:
        for i, lab in enumerate(labs):
            back = read_labels(f, i, f"id{i}")
            for c in ("d1", "d2"):
                v = lab.valid[c]
                assert np.array_equal(back.valid[c], v)
                assert np.abs(back.get(c)[v] - lab.get(c)[v]).max() <= 1 / 512 + 1e-5
                assert (back.get(c)[~v] == 0).all()
            v = lab.valid["flow"]
            assert np.abs(back.flow[v] - lab.flow[v]).max() <= 1 / 128 + 1e-5
            assert np.abs(back.confidence["d1"] - lab.confidence["d1"]).max() <= 1 / 510 + 1e-6
            assert np.array_equal(back.extras["obj_map"], lab.extras["obj_map"])
            assert back.extras["noc_d1"].dtype == np.bool_
            assert np.array_equal(back.extras["noc_d1"], lab.extras["noc_d1"])
        assert read_images(f, 2)["l2"][0, 0, 0] == 2
        both, ims = read_sample(f, 1, "id1", components=("d1", "flow"), confidence=False)
        alone = read_labels(f, 1, "id1", components=("d1", "flow"), confidence=False)
        assert both.components() == alone.components() == ("d1", "flow") and not both.confidence
        assert np.array_equal(both.d1, alone.d1) and np.array_equal(both.flow, alone.flow)
        assert ims.keys() == imgs.keys() and all(np.array_equal(ims[k], imgs[k]) for k in imgs)
        with pytest.raises(DataError, match="manifest says"):
            read_labels(f, 0, "other")
    write_shard(tmp_path / "b.h5", [ShardEntry("x", labs[0])])
    with open_shard(tmp_path / "b.h5") as f:
        assert read_sample(f, 0, "x")[1] is None  # no stored images: None, not an error
        with pytest.raises(KeyError, match="holds no images"):
            read_images(f, 0)


def _flip_byte(path, dataset: str, offset: int) -> None:
    """Invert one byte ``offset`` bytes into the stored chunk of ``dataset`` (a bit rot the checksums must catch)."""
    with h5py.File(path, "r") as f:
        off = f[dataset].id.get_chunk_info(0).byte_offset + offset
    with open(path, "r+b") as fh:
        fh.seek(off)
        b = fh.read(1)
        fh.seek(off)
        fh.write(bytes([b[0] ^ 0xFF]))


def test_flipped_byte_is_caught_by_fletcher32(tmp_path):
    p = tmp_path / "a.h5"
    write_shard(p, [ShardEntry("x", _labels(0))])
    _flip_byte(p, "s/0/d1", 10)
    ids, problems = verify_shard(p)
    assert ids == ["x"] and problems and "sample 0" in problems[0]
    with open_shard(p) as f, pytest.raises(DataError, match="corrupt"):
        read_labels(f, 0)


def test_flipped_byte_in_a_stored_image_is_a_data_error(tmp_path):
    p = tmp_path / "a.h5"
    imgs = {k: np.full((24, 40, 3), 7, np.uint8) for k in ("l1", "r1", "l2", "r2")}
    write_shard(p, [ShardEntry("x", _labels(0), imgs)])
    _flip_byte(p, "s/0/img_r2", 100)
    with open_shard(p) as f:
        with pytest.raises(DataError, match="image r2 is corrupt"):
            read_images(f, 0)
        with pytest.raises(DataError, match="image r2 is corrupt"):
            read_sample(f, 0)


def test_manifest_rejects_paths_outside_and_other_versions(tmp_path):
    with pytest.raises(DataError, match="outside"):
        inside(tmp_path, "../elsewhere.h5")
    with pytest.raises(DataError, match="outside"):
        inside(tmp_path, "/etc/passwd")
    m = Manifest(tmp_path)
    m.commit([{"sample_id": "a", "status": "ok", "shard": "shards/x.h5", "shard_index": 0}],
             {"shard": "shards/x.h5", "sha256": "0", "bytes": 1, "samples": 1, "codec": "c"})
    m.compact()
    samples, shards = m.read()
    assert samples.num_rows == 1 and shards.num_rows == 1 and not list(m.frag_dir.glob("*"))
    (tmp_path / "manifest" / "CURRENT").write_text(json.dumps({"schema_version": 99, "generation": 1}))
    with pytest.raises(DataError, match="schema version 99"):
        m.read()


def test_lock_names_the_holder_and_takes_over_stale_locks(tmp_path):
    with LabelsLock(tmp_path):
        with pytest.raises(LockedError, match=f"pid {os.getpid()}"):
            LabelsLock(tmp_path).acquire()
    assert not (tmp_path / ".lock").exists()
    (tmp_path / ".lock").write_text(json.dumps({"pid": 2**22 + 12345, "host": os.uname().nodename}))
    with LabelsLock(tmp_path) as lock:
        assert lock.holder()["pid"] == os.getpid()


def test_shard_bytes_do_not_depend_on_when_h5py_frees_its_objects(tmp_path, monkeypatch):
    """The same entries give the same bytes when every h5py dataset and group stays referenced until the file is
    closed (as when something else in the process holds on to them): HDF5 places a chunk when its dataset is
    flushed or closed, so write_shard flushes each dataset once written. Without it the two sha256 differed."""
    imgs = {k: np.full((24, 40, 3), i, np.uint8) for i, k in enumerate(("l1", "r1", "l2", "r2"))}
    entries = [ShardEntry(f"id{i}", _labels(i), imgs if i == 1 else None) for i in range(3)]
    first = write_shard(tmp_path / "a.h5", entries)
    held = []
    for name in ("create_dataset", "create_group"):
        real = getattr(h5py.Group, name)

        def keep(self, *a, _real=real, **kw):
            obj = _real(self, *a, **kw)
            held.append(obj)
            return obj

        monkeypatch.setattr(h5py.Group, name, keep)
    again = write_shard(tmp_path / "b.h5", entries)
    assert len(held) > 3 * 5  # every sample's group and datasets were kept alive
    assert (again.sha256, again.bytes) == (first.sha256, first.bytes)
