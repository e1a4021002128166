"""distill.training.batch_pool: slots are reused only after the main process dropped every tensor of their batch."""

from __future__ import annotations

import torch
from torch.utils.data import DataLoader, Dataset

from distill.training.batch_pool import BUSY, FREE, SLOT_KEY, Releaser, new_batch, new_flags, pooled

LAYOUT = [("img", (2, 3, 8, 8), torch.uint8), ("val", (2, 1, 8, 8), torch.float32), ("ok", (2, 8), torch.bool)]


class _Numbered(Dataset):
    """Batch k: img = k % 251, val = k + 0.5, ok = k odd, built in a pooled batch; ``slot``: the slot it used
    (-1: newly allocated memory)."""

    def __init__(self, flags):
        self.pool = flags

    def __len__(self):
        return 10_000

    def __getitems__(self, keys):
        b = new_batch(LAYOUT, self.pool)
        k = keys[0]
        b["img"].fill_(k % 251)
        b["val"].fill_(k + 0.5)
        b["ok"].fill_(bool(k % 2))
        b["slot"] = b[SLOT_KEY].clone() if SLOT_KEY in b else torch.tensor(-1)
        return b


def _loader(flags, n):
    return DataLoader(_Numbered(flags), batch_sampler=[[k] for k in range(n)], num_workers=2, prefetch_factor=2,
                      collate_fn=lambda b: b)


def _check(b, k):
    assert int(b["img"][0, 0, 0, 0]) == k % 251 and torch.all(b["img"] == k % 251)
    assert torch.all(b["val"] == k + 0.5) and torch.all(b["ok"] == bool(k % 2))


def test_in_process_batches_are_plain_tensors():
    b = new_batch(LAYOUT, new_flags(2, 3))
    assert SLOT_KEY not in b and not b["img"].is_shared()
    assert [tuple(b[k].shape) for k, _, _ in LAYOUT] == [s for _, s, _ in LAYOUT]
    assert new_flags(0, 3) is None


def test_dropped_batches_reuse_slots():
    flags = new_flags(2, 6)
    slots = []
    for k, b in enumerate(pooled(_loader(flags, 40), flags)):
        assert SLOT_KEY not in b
        _check(b, k)
        slots.append(int(b["slot"]))
        del b
    pooled_ones = [s for s in slots if s >= 0]
    assert set(pooled_ones) <= set(range(12))
    assert len(pooled_ones) >= 30  # 40 batches, nearly all through the 12 slots (a busy slot falls back)


def test_kept_batches_are_never_overwritten():
    flags = new_flags(2, 3)
    kept = []
    for k, b in enumerate(pooled(_loader(flags, 20), flags)):
        kept.append((k, b["val"][0], int(b["slot"])))  # a view of the batch keeps its slot busy
    for k, v, _ in kept:
        assert torch.all(v == k + 0.5)
    assert sum(s >= 0 for _, _, s in kept) == len(flags)  # each slot served once, the rest is new memory
    assert int(flags.sum()) == len(flags)  # every slot is still held (the workers fell back to new memory)


def test_releaser_frees_a_slot_only_when_every_tensor_is_gone():
    flags = new_flags(1, 2)
    flags[1] = BUSY
    r = Releaser(flags)
    batch = {"a": torch.zeros(4), "b": torch.ones(3), SLOT_KEY: torch.tensor(1)}
    b = r.track(batch)
    assert SLOT_KEY not in b
    view = b["b"][1:]
    del b, batch
    r.sweep()
    assert flags[1] == BUSY  # "a" is gone, the view of "b" is not
    del view
    r.sweep()
    assert flags[1] == FREE
