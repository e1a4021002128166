"""A LABELS folder as a ``torch.utils.data.Dataset``: full-size samples, or the trainer's augmented crops.

Every sample is a dict of tensors with the same keys either way (docs/design.md, Conventions):

    sample_id                 str, ``kitti15/<split>/<seq:06d>_<t:02d>``
    l1, r1, l2, r2            3×H×W float32 RGB in [0, 1]
    d1, d2                    1×H×W float32, positive px (d2: disparity at t+1 on the L1 grid)
    flow                      2×H×W float32 px, L1 → L2 (u right, v down)
    valid_d1, valid_d2, valid_flow   1×H×W bool; a component the labels lack is all-False

Invalid label pixels hold 0, as KITTI stores them. H×W is the image's size without augmentation and the
crop's (W, H) = ``augment.crop`` with it.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from distill.labels.errors import DataError
from distill.labels.shard import IMAGE_KEYS
from distill.labels.store import LabelStore
from distill.training.augment import Augment
from distill.training.data import (
    StoreItem,
    StoreSource,
    TrainDataset,
    _component,
    cv2_pool_off,
    images_to_float,
    worker_init,
)

# StoreSource ANDs ``valid_with`` extras into the rows of its "proxy" role only; one role serves every row here.
_ROLE = "proxy"


class LabelDataset(Dataset):
    """The ok samples of a LABELS folder (``distill generate`` output, proxies or GT) as tensors.

    Args:
        labels: the LABELS folder, or an open :class:`distill.labels.store.LabelStore`.
        root: the KITTI tree the rows' image paths are relative to (default: the tree recorded at generation).
        split, sequences, source: keep only rows of this split ("multiview", "training", ...), these sequence
            numbers, this source ("gt" or a teacher name).
        images: "auto" reads the images stored in the shards (``generate --store-images``) where present and the
            PNGs elsewhere; "kitti" always the PNGs; "shard" only the shards.
        augment: None for full-size samples; an :class:`Augment` (``Augment()`` is the trainer's
            KITTI setting: reflect-pad to 1280×384, crop 896×320, colour and zoom) for the trainer's augmentation.
        seed: the augmentation's seed; sample i of epoch e draws from ``(seed, 0, e, i)``, so it is reproducible.
        valid_with: prefix of boolean extras ANDed into the validity (``"consistent"``: the OpenCV teacher's
            consistency checks), as ``[train] proxy_valid_with``.
    Raises:
        DataError: not a labels folder, or no ok row matches the filters.
    """

    def __init__(self, labels: str | Path | LabelStore, root: str | Path | None = None, *, split: str | None = None,
                 sequences: Sequence[int] | None = None, source: str | None = None, images: str = "auto",
                 augment: Augment | None = None, seed: int = 0, valid_with: str | None = None) -> None:
        store = labels if isinstance(labels, LabelStore) else LabelStore(labels)
        self.ids: list[str] = store.ids(split=split, sequences=sequences, source=source, status="ok")
        if not self.ids:
            raise DataError(store.root, f"no ok samples match split={split} sequences={sequences} source={source}")
        items = [StoreItem(_ROLE, sid) for sid in self.ids]
        self.source = StoreSource({_ROLE: store}, items, Path(root) if root is not None else None, images, valid_with)
        self.augment, self.epoch = augment, 0
        self._augmented = TrainDataset(self.source, augment, seed) if augment is not None else None

    def __len__(self) -> int:
        return len(self.ids)

    def set_epoch(self, epoch: int) -> None:
        """Draw the augmentation of ``epoch`` from now on (as ``DistributedSampler.set_epoch``); no effect without."""
        self.epoch = int(epoch)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor | str]:
        """Sample ``i`` (0 ≤ i < len) as the dict of the module docstring."""
        if not 0 <= i < len(self):
            raise IndexError(f"sample {i} out of range for {len(self)} samples")
        if self._augmented is not None:
            out: dict = images_to_float(self._augmented[(i, self.epoch, i)])
        else:
            out = _full_size(*self.source.load(i))
        return {"sample_id": self.ids[i], **out}

    def loader(self, batch_size: int = 1, *, shuffle: bool = False, workers: int = 0) -> DataLoader:
        """A DataLoader over this dataset whose worker processes are safe to fork after OpenCV has run here.

        Batches stack samples, so ``batch_size`` > 1 needs equal sizes: an ``augment`` crop, or a tree whose
        images share one size (real KITTI's vary between 1224×370 and 1242×376).
        """
        return _ForkSafeLoader(self, batch_size=batch_size, shuffle=shuffle, num_workers=workers,
                               worker_init_fn=worker_init if workers > 0 else None)


def _full_size(images: dict[str, np.ndarray], labels) -> dict[str, torch.Tensor]:
    """H×W×3 uint8 images and Labels → the module docstring's C×H×W tensors (invalid label pixels set to 0)."""
    shape = images["l1"].shape[:2]
    out = {k: torch.from_numpy(np.ascontiguousarray(images[k].transpose(2, 0, 1))).float().div_(255)
           for k in IMAGE_KEYS}
    for c in ("d1", "d2", "flow"):
        value, valid = _component(labels, c, shape)
        value = np.where(valid[..., None], value, 0) if c == "flow" else np.where(valid, value, 0)
        chw = value.transpose(2, 0, 1) if c == "flow" else value[None]
        out[c] = torch.from_numpy(np.ascontiguousarray(chw, dtype=np.float32))
        out[f"valid_{c}"] = torch.from_numpy(np.ascontiguousarray(valid, dtype=bool)[None])
    return out


class _ForkSafeLoader(DataLoader):
    """Starts its workers with OpenCV's thread pool off: a worker forked from a process whose pool is live hangs
    at its first parallel OpenCV call (distill.training.data.cv2_pool_off)."""

    def __iter__(self):
        with cv2_pool_off():
            return super().__iter__()  # the workers are forked here, when the iterator is built
