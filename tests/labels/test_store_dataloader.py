"""LabelStore: lookups, filters, and safety under a torch DataLoader with 2 worker processes."""

from __future__ import annotations

import numpy as np
import pytest

from distill.labels.errors import DataError
from distill.labels.manifest import Manifest
from distill.labels.shard import ShardEntry, write_shard
from distill.labels.store import LabelStore
from tests.labels.test_shard_store import _labels


def _folder(tmp_path, n=6):
    m = Manifest(tmp_path)
    for s in range(2):
        entries = [ShardEntry(f"kitti15/multiview/{s:06d}_{t:02d}", _labels(10 * s + t)) for t in range(n // 2)]
        rel = f"shards/multiview/s{s}.h5"
        info = write_shard(tmp_path / rel, entries)
        rows = [{"sample_id": e.sample_id, "split": "multiview", "seq": s, "t": t, "source": "det", "status": "ok",
                 "shard": rel, "shard_index": t} for t, e in enumerate(entries)]
        m.commit(rows, {"shard": rel, "sha256": info.sha256, "bytes": info.bytes, "samples": info.samples,
                        "codec": info.codec})
    m.compact()
    return tmp_path


def test_store_filters_and_reads(tmp_path):
    store = LabelStore(_folder(tmp_path))
    assert len(store) == 6
    assert store.ids(sequences=[1]) == [f"kitti15/multiview/000001_{t:02d}" for t in range(3)]
    assert store.ids(source="gt") == []
    lab = store.read("kitti15/multiview/000001_02")
    ref = _labels(12)
    v = ref.valid["d1"]
    assert np.abs(lab.d1[v] - ref.d1[v]).max() <= 1 / 512 + 1e-5
    with pytest.raises(KeyError):
        store.read_images("kitti15/multiview/000001_02")
    with pytest.raises(KeyError):
        store.row("nope")
    with pytest.raises(DataError, match="not a labels folder"):
        LabelStore(tmp_path / "missing")


class _DS:
    def __init__(self, store):
        self.store, self.ids = store, store.ids()

    def __len__(self):
        return len(self.ids)

    def __getitem__(self, i):
        import os

        lab = self.store.read(self.ids[i])
        return i, float(lab.d1.sum()), os.getpid()


def test_store_under_dataloader_with_two_workers(tmp_path):
    torch = pytest.importorskip("torch")
    store = LabelStore(_folder(tmp_path))
    store.read(store.ids()[0])  # open a handle in the parent first: workers must not reuse it
    expect = {i: float(store.read(sid).d1.sum()) for i, sid in enumerate(store.ids())}
    dl = torch.utils.data.DataLoader(_DS(store), batch_size=None, num_workers=2, shuffle=True)
    got, pids = {}, set()
    for i, s, pid in dl:
        got[int(i)] = float(s)
        pids.add(int(pid))
    assert got == expect and len(pids) == 2
