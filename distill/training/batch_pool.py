"""Shared-memory batch slots that DataLoader workers reuse instead of allocating a new segment per batch.

Why: a worker's batch reaches the main process as shared memory, and a new segment per batch (what
default_collate does) makes the worker page-fault and zero every page of it again: 36 MB per 896×320 batch
of 4, ~2,200 faults and ~5 ms per sample on the dev VM, a sixth of a worker's time (docs/training.md).

Safety: a slot is rewritten only after the main process has let go of it. Each worker owns ``per_worker``
slots of a small shared flag array; it marks a slot busy before filling it and ships its index with the
batch (key :data:`SLOT_KEY`). The main side (:class:`Releaser`, driven by :func:`pooled`) keeps a weak
reference to each received slot's storage and clears the flag only once that storage is gone, i.e. once no
tensor in the main process uses it (the caller kept the batch, or a view of it: the slot stays busy). A
worker whose slots are all busy allocates a new segment, exactly as without the pool, so a slow or greedy
consumer costs speed, never data. Without a pool (``flags`` None, or in-process loading) nothing changes.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence

import torch
from torch.multiprocessing.reductions import StorageWeakRef
from torch.utils.data import get_worker_info

SLOT_KEY = "_pool_slot"  # 0-d int64 tensor in a pooled batch; :func:`pooled` removes it
FREE, BUSY = 0, 1
ALIGN = 64  # byte alignment of each tensor inside a slot (cache line; every dtype's itemsize divides it)

Layout = Sequence[tuple[str, tuple[int, ...], torch.dtype]]

_slots: dict[int, tuple[tuple, torch.UntypedStorage]] = {}  # this worker's slot index -> (layout, storage)


def new_flags(workers: int, per_worker: int) -> torch.Tensor | None:
    """The shared flag array of a loader with ``workers`` processes (None for in-process loading)."""
    if workers <= 0:
        return None
    return torch.zeros(workers * per_worker, dtype=torch.uint8).share_memory_()


def _nbytes(shape: tuple[int, ...], dtype: torch.dtype) -> int:
    """Bytes a tensor of ``shape`` takes in a slot, rounded up to ALIGN."""
    return -(-math.prod(shape) * torch.empty(0, dtype=dtype).element_size() // ALIGN) * ALIGN


def _views(storage: torch.UntypedStorage, layout: Layout) -> dict[str, torch.Tensor]:
    out, offset = {}, 0
    for key, shape, dtype in layout:
        item = torch.empty(0, dtype=dtype).element_size()
        out[key] = torch.empty(0, dtype=dtype).set_(storage, offset // item, shape)
        offset += _nbytes(shape, dtype)
    return out


def _shared(layout: Layout) -> torch.UntypedStorage:
    return torch.UntypedStorage._new_shared(sum(_nbytes(s, d) for _, s, d in layout))


def new_batch(layout: Layout, flags: torch.Tensor | None) -> dict[str, torch.Tensor]:
    """Uninitialised batch tensors of ``layout`` ((key, shape, dtype) each).

    In the main process: ordinary tensors. In a DataLoader worker: shared memory (a batch travels to the main
    process as a handle, not a copy), taken from a free slot of this worker when ``flags`` is given (the batch
    then carries :data:`SLOT_KEY`), else newly allocated.
    """
    info = get_worker_info()
    if info is None:
        return {k: torch.empty(s, dtype=d) for k, s, d in layout}
    if flags is not None:
        per = len(flags) // info.num_workers
        key = tuple((k, tuple(s), d) for k, s, d in layout)
        for slot in range(info.id * per, (info.id + 1) * per):
            if flags[slot] != FREE:
                continue
            held = _slots.get(slot)
            if held is None or held[0] != key:
                held = _slots[slot] = (key, _shared(layout))
            flags[slot] = BUSY
            return {**_views(held[1], layout), SLOT_KEY: torch.tensor(slot)}
    return _views(_shared(layout), layout)


class Releaser:
    """Main-process side of the pool: clears a slot's flag once nothing in this process uses its batch."""

    def __init__(self, flags: torch.Tensor) -> None:
        self.flags = flags
        self._held: list[tuple[int, list[StorageWeakRef]]] = []

    def track(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Remove the slot marker from ``batch`` and watch its storages; returns the batch."""
        slot = batch.pop(SLOT_KEY, None)
        if slot is not None:  # one storage per tensor is watched: correct even if they were mapped apart
            self._held.append((int(slot), [StorageWeakRef(t.untyped_storage()) for t in batch.values()]))
        return batch

    def sweep(self) -> None:
        """Free the slots none of whose storages this process references any more."""
        keep = []
        for slot, refs in self._held:
            if all(r.expired() for r in refs):
                self.flags[slot] = FREE
            else:
                keep.append((slot, refs))
        self._held = keep


def pooled(loader: Iterable[dict[str, torch.Tensor]], flags: torch.Tensor | None) -> Iterator[dict]:
    """Iterate ``loader`` (whose dataset was given ``flags``), returning each slot once its batch is dropped."""
    if flags is None:
        yield from loader
        return
    releaser = Releaser(flags)
    for batch in loader:
        releaser.sweep()
        yield releaser.track(batch)
