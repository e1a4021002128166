"""LabelStore: random access to a LABELS folder's samples by id, safe under a torch DataLoader.

The store pickles as its folder path and manifest table only. HDF5 files are opened lazily, once per
process: the cache is keyed on ``os.getpid()``, so a forked or spawned DataLoader worker never reuses a
handle opened by its parent (an HDF5 handle must not cross a fork).
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from distill.labels.errors import DataError
from distill.labels.manifest import Manifest, inside
from distill.labels.schema import Labels
from distill.labels.shard import (
    checksummed_metadata,
    has_images,
    open_shard,
    read_images,
    read_labels,
    read_sample,
    sha256_file,
)


class LabelStore:
    """Read labels of a LABELS folder written by ``distill generate``.

    Args:
        labels_dir: the LABELS folder (holds ``manifest/`` and ``shards/``).
    """

    def __init__(self, labels_dir: str | Path) -> None:
        self.root = Path(labels_dir)
        if not (self.root / "manifest").is_dir():
            raise DataError(self.root, "not a labels folder (no manifest/; run distill generate first)")
        self._samples, self._shards = Manifest(self.root).read()
        ids = self._samples.column("sample_id").to_pylist()
        self._index = {sid: i for i, sid in enumerate(ids)}
        self._files: dict[str, object] = {}
        self._pid = os.getpid()
        self._where: dict[str, tuple] | None = None  # sample_id -> (status, shard, shard_index, error, quant), lazily
        self._sha: dict[str, str] | None = None  # shard -> sha256 from the shard table, lazily

    # -- pickling: the path and tables travel, the open files (and the lookup dict) do not
    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_files"], state["_where"] = {}, None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._pid = os.getpid()

    def __len__(self) -> int:
        return self._samples.num_rows

    def table(self, split: str | None = None, sequences: Sequence[int] | None = None, source: str | None = None,
              status: str | None = "ok") -> pa.Table:
        """Manifest rows, filtered by split, sequence numbers, source ("gt" or a teacher) and status."""
        t = self._samples
        mask = pa.array(np.ones(t.num_rows, dtype=bool))
        if split is not None:
            mask = pc.and_(mask, pc.equal(t["split"], split))
        if sequences is not None:
            mask = pc.and_(mask, pc.is_in(t["seq"], value_set=pa.array(list(sequences), type=pa.int32())))
        if source is not None:
            mask = pc.and_(mask, pc.equal(t["source"], source))
        if status is not None:
            mask = pc.and_(mask, pc.equal(t["status"], status))
        return t.filter(mask)

    def shards(self) -> pa.Table:
        """The shard table: shard, sha256, bytes, samples, codec."""
        return self._shards

    def ids(self, **filters: object) -> list[str]:
        """Sample ids of :meth:`table` with the same filters."""
        return self.table(**filters).column("sample_id").to_pylist()  # type: ignore[arg-type]

    def row(self, sample_id: str) -> dict:
        """The manifest row of ``sample_id`` as a dict; KeyError if unknown."""
        if sample_id not in self._index:
            raise KeyError(f"{sample_id} is not in {self.root}")
        return self._samples.slice(self._index[sample_id], 1).to_pylist()[0]

    def _file(self, rel: str):
        if self._pid != os.getpid():  # forked after opening: never reuse the parent's handles
            self._files, self._pid = {}, os.getpid()
        f = self._files.get(rel)
        if f is None:
            path = inside(self.root, rel)
            self._check_sha256(rel, path)
            f = self._files[rel] = open_shard(path)
        return f

    def _check_sha256(self, rel: str, path: Path) -> None:
        """For a shard written before HDF5 checksummed its metadata (shard.checksummed_metadata): DataError
        unless its bytes are those the manifest recorded, once per shard and process, before HDF5 parses it. Such
        a shard's headers and heaps have no checksum: a damaged one can decode into wrong values, and libhdf5 can
        crash on a damaged heap (found by tests/reliability/test_fuzz_parsers.py). The hash costs ~0.7 ms per MB."""
        if checksummed_metadata(path):
            return
        if self._sha is None:
            self._sha = dict(zip(self._shards.column("shard").to_pylist(), self._shards.column("sha256").to_pylist(),
                                 strict=True))
        want = self._sha.get(rel)
        if want is None:
            raise DataError(path, "shard is not in the manifest's shard table")
        if not path.is_file():
            raise DataError(path, "shard file is missing")
        if sha256_file(path) != want:
            raise DataError(path, f"sha256 differs from the manifest: the shard changed or is damaged (distill "
                                  f"manifest repair {self.root} relabels it)")

    def _locate(self, sample_id: str) -> tuple[object, int, dict | None]:
        # A dict of the five columns this needs, built once per process: a full row() is ~0.35 ms of pyarrow
        # per call, and a training loader locates every sample twice (labels, images).
        if self._where is None:
            cols = [self._samples.column(c).to_pylist() for c in ("status", "shard", "shard_index", "error", "quant")]
            self._where = dict(zip(self._samples.column("sample_id").to_pylist(), zip(*cols, strict=True), strict=True))
        if sample_id not in self._where:
            raise KeyError(f"{sample_id} is not in {self.root}")
        status, shard, index, error, quant = self._where[sample_id]
        if status != "ok" or not shard or index is None:
            raise KeyError(f"{sample_id} has no labels (status {status}: {error})")
        return self._file(shard), int(index), row_quant(quant, self.root, sample_id)

    def read(self, sample_id: str, components: Sequence[str] | None = None, confidence: bool = True,
             extras: bool = True) -> Labels:
        """The sample's Labels (float32 px at KITTI precision, bool masks, extras).

        ``components`` (subset of d1, d2, flow; None = all) reads only those values and masks (and their
        confidences unless ``confidence=False``); ``extras=False`` skips the extras. Unread arrays cost nothing.
        """
        f, k, quant = self._locate(sample_id)
        return read_labels(f, k, sample_id, components, confidence, extras, quant)  # type: ignore[arg-type]

    def read_sample(self, sample_id: str, components: Sequence[str] | None = None, confidence: bool = True,
                    extras: bool = True) -> tuple[Labels, dict[str, np.ndarray] | None]:
        """:meth:`read` and :meth:`read_images` in one lookup; the images are None where none are stored."""
        f, k, quant = self._locate(sample_id)
        return read_sample(f, k, sample_id, components, confidence, extras, quant)  # type: ignore[arg-type]

    def has_images(self, sample_id: str) -> bool:
        """Whether the sample's shard holds its input images (generate --store-images)."""
        f, k, _ = self._locate(sample_id)
        return has_images(f, k, sample_id)  # type: ignore[arg-type]

    def read_images(self, sample_id: str) -> dict[str, np.ndarray]:
        """l1/r1/l2/r2 H×W×3 uint8 RGB if stored (generate --store-images), else KeyError."""
        f, k, _ = self._locate(sample_id)
        return read_images(f, k, sample_id)  # type: ignore[arg-type]

    def close(self) -> None:
        for f in self._files.values():
            f.close()  # type: ignore[attr-defined]
        self._files = {}

    def __del__(self) -> None:
        try:
            if self._pid == os.getpid():
                self.close()
        except Exception:  # noqa: BLE001  (interpreter shutdown)
            pass


def row_quant(text: str | None, root: Path, sample_id: str) -> dict | None:
    """A row's ``quant`` ({array: [dtype, scale, offset]}): what the sample's array table in its shard must match
    (distill.labels.layout.check_metas). None for a row without one."""
    if not text:
        return None
    try:
        quant = json.loads(text)
    except ValueError as e:
        raise DataError(root / "manifest", f"{sample_id}: unreadable quant column ({e})") from e
    if not isinstance(quant, dict):
        raise DataError(root / "manifest", f"{sample_id}: quant column is not a mapping")
    return quant
