"""TrainDataset batches: __getitems__ (augmented in place into the batch) equals stacking __getitem__, in-process
and through a 2-worker DataLoader (shared-memory batches)."""

from __future__ import annotations

import torch
from torch.utils.data import DataLoader

from students.data import TrainDataset, loader_kwargs
from students.stages import Augment
from tests.students._fake import WarpedTexture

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
    got = list(DataLoader(ds, batch_sampler=KEYS, **loader_kwargs(2)))
    assert len(got) == len(KEYS)
    for batch, keys in zip(got, KEYS, strict=True):
        _assert_same(batch, _stacked(ds, keys))
