"""Training data: sources of (images, Labels), a deterministic step sampler and the augmented Dataset.

A sample is a pure function of (seed, stage salt, epoch, position q): the sampler maps the global
step to positions q = step·B·world + rank·B + j, the epoch to a seeded permutation, and the
augmentation draws from ``default_rng([seed, salt, epoch, q])``. Resuming at step s therefore
replays exactly the batches an uninterrupted run would have seen, with any number of workers,
and ranks of a DistributedDataParallel run see disjoint slices of the same global batch.
"""

from __future__ import annotations

import copy
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset, Sampler, default_collate

from distill.labels.errors import DataError
from distill.labels.kitti_png import read_disp_png, read_flow_png, read_image
from distill.labels.memory import keep_freed_memory
from distill.labels.schema import Labels
from distill.labels.shard import IMAGE_KEYS
from distill.labels.tree import check_tree, image_path
from distill.training.augment import Augment, augment_sample, empty_sample
from distill.training.batch_pool import new_batch, new_flags, pooled


@dataclass(frozen=True)
class StoreItem:
    """One manifest row to train on: which store (role name) and which sample id."""

    store: str
    sample_id: str


class StoreSource:
    """Rows of one or more LabelStores (picklable: the stores open their HDF5 lazily per process).

    images: "kitti" reads the row's l1/r1/l2/r2 PNGs under ``root`` (default: the row's kitti_root; they must be
    the files the row was labelled from, distill.labels.tree: a moved tree is read, another refused); "shard" reads
    the images stored with ``generate --store-images`` (KeyError where a shard has none); "auto" reads the
    shard's images where stored and the PNGs elsewhere (shard images are ~2× faster to load: no PNG decoding;
    docs/training.md).

    transform: ``transform(item, labels) -> Labels``, applied to every row's labels after they are read (and
    masked by ``valid_with``), before augmentation; None: the labels as stored. An experiment's hook
    (``Plan.label_transform``, e.g. experiments/lr_check's probes): it enters no run key or config, so the caller's
    run folder must say what it changed. DataLoader workers receive it with the source: under a start method
    other than fork it must pickle (a module-level function or a functools.partial of one).

    confidence: read the "proxy" rows' confidences too (``[train] proxy_weight = "confidence"``); False: values,
    masks and the masking extras only. The other rows' confidence is 1 where valid (``Labels.confidence_of``).
    """

    def __init__(self, stores: Mapping[str, object], items: Sequence[StoreItem], root: Path | None = None,
                 images: str = "kitti", valid_with: str | None = None,
                 transform: Callable[[StoreItem, Labels], Labels] | None = None, confidence: bool = False) -> None:
        if images not in ("kitti", "shard", "auto"):
            raise ValueError(f"images must be 'kitti', 'shard' or 'auto', got {images!r}")
        self.stores, self.items, self.root, self.images = dict(stores), list(items), root, images
        self.valid_with = valid_with  # prefix of boolean extras ANDed into "proxy" rows' validity
        self.transform = transform
        self.confidence = confidence  # TrainDataset then ships conf_d1, conf_d2, conf_flow

    def __len__(self) -> int:
        return len(self.items)

    def name(self, i: int) -> str:
        return self.items[i].sample_id

    def load(self, i: int) -> tuple[dict[str, np.ndarray], Labels]:
        imgs, labels = self._load(i)
        return (imgs, labels) if self.transform is None else (imgs, self.transform(self.items[i], labels))

    def _load(self, i: int) -> tuple[dict[str, np.ndarray], Labels]:
        item = self.items[i]
        store = self.stores[item.store]
        masked = bool(self.valid_with) and item.store == "proxy"
        conf = self.confidence and item.store == "proxy"
        # only what the loss needs: values and masks (+ the extras that mask them, the confidences that weigh them)
        if self.images == "kitti":
            labels, imgs = store.read(item.sample_id, confidence=conf, extras=masked), None
        else:  # labels and stored images through one lookup
            labels, imgs = store.read_sample(item.sample_id, confidence=conf, extras=masked)
            if imgs is None and self.images == "shard":
                raise KeyError(f"{item.sample_id}: its shard holds no images (generate without --store-images)")
        if masked:
            labels = and_extras(labels, self.valid_with, item.sample_id)
        if imgs is not None:
            return imgs, labels
        row = store.row(item.sample_id)
        check_tree([row], self.root, store.root)  # 4 stats: never one tree's labels with another's images
        # each path resolved and held inside its root (symlinks followed): a row never opens a file outside it
        return {k: read_image(image_path(row, k, self.root, store.root)) for k in IMAGE_KEYS}, labels


def masked_components(labels: Labels, prefix: str) -> list[str]:
    """The components c of ``labels`` that carry a boolean extra ``<prefix>_<c>`` (what and_extras masks)."""
    return [c for c in labels.valid if f"{prefix}_{c}" in labels.extras]


def and_extras(labels: Labels, prefix: str, where: str) -> Labels:
    """Labels whose valid[c] is ANDed with the boolean extra ``<prefix>_<c>``; DataError if none exists."""
    valid = dict(labels.valid)
    hit = masked_components(labels, prefix)
    if not hit:
        raise DataError(Path(where), f"labels have no '{prefix}_<component>' extras to mask with")
    for c in hit:
        valid[c] = valid[c] & labels.extras[f"{prefix}_{c}"].astype(bool)
    return replace(labels, valid=valid)


class TreeGTPairs:
    """GT pairs read straight from a KITTI-layout tree: each entry holds the 4 image paths and the GT
    folder → file mapping of ``distill.kitti.Sample`` (d1 = disp_occ_0, d2 = disp_occ_1, flow = flow_occ)."""

    def __init__(self, entries: Sequence[tuple[str, Mapping[str, Path], Mapping[str, Path]]]) -> None:
        self.entries = list(entries)  # (sample_id, {l1..r2: path}, {gt folder: path})

    def __len__(self) -> int:
        return len(self.entries)

    def name(self, i: int) -> str:
        return self.entries[i][0]

    def load(self, i: int) -> tuple[dict[str, np.ndarray], Labels]:
        sid, paths, gt = self.entries[i]
        for need in ("disp_occ_0", "disp_occ_1", "flow_occ"):
            if need not in gt:
                raise DataError(paths["l1"], f"sample {sid} has no {need} GT")
        return {k: read_image(paths[k]) for k in IMAGE_KEYS}, gt_labels(gt)


def gt_labels(gt: Mapping[str, Path]) -> Labels:
    """A pair's KITTI GT files (folder name → path: disp_occ_0, disp_occ_1, flow_occ) as Labels: D1, D2 H×W and
    flow H×W×2 in px, valid where the files hold a value."""
    d1, v1 = read_disp_png(gt["disp_occ_0"])
    d2, v2 = read_disp_png(gt["disp_occ_1"])
    fl, vf = read_flow_png(gt["flow_occ"])
    return Labels(d1=d1, d2=d2, flow=fl, valid={"d1": v1, "d2": v2, "flow": vf})


def _component(labels: Labels, name: str, shape: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(values, valid) of a component; an absent one is all-invalid so the loss ignores it."""
    value = getattr(labels, name)
    if value is None:
        return np.zeros(shape + ((2,) if name == "flow" else ()), np.float32), np.zeros(shape, bool)
    return value, labels.valid[name]


def _confidences(labels: Labels, shape: tuple[int, int]) -> tuple[np.ndarray, ...]:
    """H×W float32 confidence of d1, d2, flow (``Labels.confidence_of``; 0 for an absent component)."""
    return tuple(labels.confidence_of(c) if getattr(labels, c) is not None else np.zeros(shape, np.float32)
                 for c in ("d1", "d2", "flow"))


class TrainDataset(Dataset):
    """Augmented samples; index with the (index, epoch, q) keys of :class:`StepSampler`.

    Returns a dict of tensors: l1, r1, l2, r2 3×H×W **uint8** (0–255; :func:`images_to_float` turns a batch
    into float32 [0, 1] in the main process, so workers ship 4× less); d1, d2 1×H×W and flow 2×H×W float32
    in positive px; valid_d1, valid_d2, valid_flow 1×H×W bool; H×W = the stage's crop. With a source whose
    ``confidence`` is set, also conf_d1, conf_d2, conf_flow 1×H×W float32 in [0, 1] (the loss weights).
    """

    def __init__(self, source, augment_cfg: Augment, seed: int = 0, salt: int = 0, train: bool = True) -> None:
        self.source, self.cfg, self.seed, self.salt, self.train = source, augment_cfg, int(seed), int(salt), train
        self.pool: torch.Tensor | None = None  # shared batch-slot flags (distill.training.batch_pool); set by batches()
        self.confidence = bool(getattr(source, "confidence", False))

    def __len__(self) -> int:
        return len(self.source)

    def __getitem__(self, key) -> dict[str, torch.Tensor]:
        return {k: torch.from_numpy(v) for k, v in self._sample(key).items()}

    def __getitems__(self, keys: Sequence) -> dict[str, torch.Tensor]:
        """A whole batch (what a DataLoader fetches with auto-collation; :func:`collate` passes it through).

        Each sample is augmented straight into its slot of the batch tensors, which a DataLoader worker
        allocates in shared memory (reused across batches when :attr:`pool` is set, see :func:`batches`): no
        per-sample arrays and no collate copy (measured: docs/training.md).
        Values are exactly those of stacking :meth:`__getitem__` over ``keys`` (a test).
        """
        slot = empty_sample(self.cfg.crop, self.confidence)
        layout = [(k, (len(keys), *v.shape), torch.from_numpy(v[:0]).dtype) for k, v in slot.items()]
        batch = new_batch(layout, self.pool)
        arrays = {k: batch[k].numpy() for k in slot}
        for i, key in enumerate(keys):
            self._sample(key, {k: a[i] for k, a in arrays.items()})
        return batch

    def _sample(self, key, out: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
        index, epoch, q = key if isinstance(key, tuple) else (int(key), 0, int(key))
        imgs, labels = self.source.load(index)
        shape = imgs["l1"].shape[:2]
        d1, m1 = _component(labels, "d1", shape)
        d2, m2 = _component(labels, "d2", shape)
        fl, mf = _component(labels, "flow", shape)
        rng = np.random.default_rng([self.seed, self.salt, int(epoch), int(q)])
        conf = _confidences(labels, shape) if self.confidence else None
        return augment_sample(imgs, d1, d2, fl, m1, m2, mf, self.cfg, rng, out, conf)  # C×H×W arrays of the crop


def collate(batch):
    """DataLoader collate_fn: a batch that :meth:`TrainDataset.__getitems__` built as it is, else default_collate."""
    return batch if isinstance(batch, dict) else default_collate(batch)


def images_to_float(batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """The batch with its uint8 images (l1, r1, l2, r2) as float32 in [0, 1]; everything else as is.

    Call it in the main process (after ``.to(device)``: on a GPU the conversion is free and the copy 4× smaller).
    """
    out = dict(batch)
    for k in IMAGE_KEYS:
        if k in out and out[k].dtype == torch.uint8:
            out[k] = torch.mul(out[k], 1 / 255)  # one pass to float32 (.float().mul_() makes two)
    return out


def worker_init(_worker_id: int) -> None:
    """One math thread per DataLoader worker (the workers are the parallelism, threads inside them only contend),
    and freed sample arrays kept in the worker's heap (distill.labels.memory: no page faults on every new sample)."""
    import cv2

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    keep_freed_memory()


PREFETCH = 4  # batches in flight per DataLoader worker


def loader_kwargs(workers: int, pin_memory: bool = False) -> dict:
    """The DataLoader settings of every training loader (measured: docs/training.md, benchmarks/bench_loader.py).

    prefetch 4 batches per worker; one math thread per worker; no persistent workers: a training loader is
    iterated exactly once (the sampler spans the whole stage), so persisting would only keep processes alive.
    :func:`batches` is the loader built from them; a DataLoader built directly must start its workers
    (``iter``) inside :func:`cv2_pool_off`.
    """
    if workers <= 0:
        return {"num_workers": 0, "pin_memory": pin_memory, "collate_fn": collate}
    return {"num_workers": workers, "pin_memory": pin_memory, "prefetch_factor": PREFETCH, "persistent_workers": False,
            "worker_init_fn": worker_init, "collate_fn": collate}


def batches(ds: TrainDataset, sampler: Sampler, workers: int, pin_memory: bool = False) -> Iterator[dict]:
    """The batches of ``sampler`` from a DataLoader with :func:`loader_kwargs`, the workers reusing shared-memory
    batch slots (distill.training.batch_pool: prefetch + 3 per worker, each rewritten only once this process has
    dropped every tensor of its last batch). Iterate it like the DataLoader."""
    pooled_ds = copy.copy(ds)  # the caller's dataset is left as it is
    pooled_ds.pool = new_flags(workers, PREFETCH + 3)
    loader = DataLoader(pooled_ds, batch_sampler=sampler, **loader_kwargs(workers, pin_memory))
    with cv2_pool_off():
        it = iter(loader)  # forks the workers
    yield from pooled(it, pooled_ds.pool)


@contextmanager
def cv2_pool_off() -> Iterator[None]:
    """OpenCV's thread pool off in this process for the duration (forking DataLoader workers inside it).

    The pool does not survive fork: a forked worker that touches it (worker_init's cv2.setNumThreads, or any
    parallel cv2 call) waits forever on its parent's threads (in pthread_cond_destroy; reproduced by
    tests/training/test_data.py). A process that has run e.g. an in-process validation pass has a live pool,
    so the workers are forked while it is off, and this process gets its threads back afterwards.
    """
    import cv2

    n = cv2.getNumThreads()
    cv2.setNumThreads(1)
    try:
        yield
    finally:
        cv2.setNumThreads(n)


def permutation(n: int, seed: int, salt: int, epoch: int) -> np.ndarray:
    """The epoch's sample order (the official pipeline shuffles the whole list every epoch)."""
    return np.random.default_rng([seed, salt, epoch, 0x5EED]).permutation(n)


class StepSampler(Sampler):
    """Batches of (index, epoch, q) keys for steps [start_step, steps) on one rank.

    Global batch = batch × world; rank r takes positions r·batch … (r+1)·batch − 1 of each global
    batch (a DistributedSampler over one infinite, epoch-permuted stream).
    """

    def __init__(self, n: int, batch: int, steps: int, seed: int = 0, salt: int = 0, start_step: int = 0,
                 rank: int = 0, world: int = 1) -> None:
        if n <= 0:
            raise ValueError("no samples to train on")
        self.n, self.batch, self.steps, self.seed, self.salt = n, batch, steps, seed, salt
        self.start_step, self.rank, self.world = start_step, rank, world

    def __len__(self) -> int:
        return max(self.steps - self.start_step, 0)

    def keys(self, step: int) -> list[tuple[int, int, int]]:
        out = []
        for j in range(self.batch):
            q = step * self.batch * self.world + self.rank * self.batch + j
            epoch = q // self.n
            out.append((int(permutation(self.n, self.seed, self.salt, epoch)[q % self.n]), epoch, q))
        return out

    def __iter__(self) -> Iterator[list[tuple[int, int, int]]]:
        for step in range(self.start_step, self.steps):
            yield self.keys(step)
