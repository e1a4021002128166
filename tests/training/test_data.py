"""TrainDataset batches: __getitems__ (augmented in place into the batch) equals stacking __getitem__, in-process
through a 2-worker DataLoader (shared-memory batches), and through the trainer's pooled loader (reused slots)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import torch
from torch.utils.data import DataLoader

from distill.training.augment import Augment
from distill.training.data import TrainDataset, batches, cv2_pool_off, loader_kwargs
from tests.training._fake import WarpedTexture

AUG = Augment(pad_to=(144, 72), crop=(112, 56), color_p=0.5, zoom_p=0.5)  # 128×64 scenes: reflect padding is hit
KEYS = [[(i, e, 7 * e + i) for i in range(4)] for e in range(3)]


def _stacked(ds, keys):
    items = [ds[k] for k in keys]
    return {k: torch.stack([it[k] for it in items]) for k in items[0]}


def _assert_same(a, b):
    assert a.keys() == b.keys()
    for k in a:
        assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
        assert torch.equal(a[k], b[k]), k


def test_getitems_equals_stacked_items():
    ds = TrainDataset(WarpedTexture(4), AUG, seed=5)
    for keys in KEYS:
        batch = ds.__getitems__(keys)
        assert batch["l1"].shape == (4, 3, 56, 112) and batch["l1"].dtype == torch.uint8
        assert batch["flow"].shape == (4, 2, 56, 112) and batch["valid_d1"].dtype == torch.bool
        _assert_same(batch, _stacked(ds, keys))
    assert not torch.equal(ds.__getitems__(KEYS[0])["l1"], ds.__getitems__(KEYS[1])["l1"])  # keys matter


def test_two_worker_loader_delivers_the_same_batches():
    ds = TrainDataset(WarpedTexture(4), AUG, seed=5)
    with cv2_pool_off():  # forking under a live OpenCV pool hangs the workers (the test below)
        it = iter(DataLoader(ds, batch_sampler=KEYS, **loader_kwargs(2)))
    got = list(it)
    assert len(got) == len(KEYS)
    for batch, keys in zip(got, KEYS, strict=True):
        _assert_same(batch, _stacked(ds, keys))


def test_pooled_loader_delivers_the_same_batches_and_reuses_slots():
    ds = TrainDataset(WarpedTexture(4), AUG, seed=5)
    keys = [[(i, e, 4 * e + i) for i in range(4)] for e in range(24)]  # more batches than the 2 × 7 slots
    for batch, k in zip(batches(ds, keys, 2), keys, strict=True):
        _assert_same(batch, _stacked(ds, k))  # no slot marker left, values exact (slot reuse: test_batch_pool)
        del batch
    assert ds.pool is None  # the caller's dataset is not changed


FORK_UNDER_LIVE_POOL = """
import cv2, numpy as np
from distill.training.data import TrainDataset, batches
from distill.training.augment import Augment
from tests.training._fake import WarpedTexture
cv2.setNumThreads(2)
cv2.resize(np.zeros((1000, 1000, 3), np.uint8), (500, 500), interpolation=cv2.INTER_AREA)  # starts the pool
ds = TrainDataset(WarpedTexture(4), Augment(pad_to=(144, 72), crop=(112, 56)), seed=5)
n = sum(1 for _ in batches(ds, [[(i, 0, i) for i in range(2)]] * 3, 2))
print(n, cv2.getNumThreads())
"""


def test_workers_fork_safely_after_this_process_used_opencv_threads():
    # an in-process validation pass starts OpenCV's pool; workers forked under it would hang forever
    repo = Path(__file__).resolve().parents[2]
    out = subprocess.run([sys.executable, "-c", FORK_UNDER_LIVE_POOL], cwd=repo, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["3", "2"]  # every batch arrived; this process has its 2 threads back
