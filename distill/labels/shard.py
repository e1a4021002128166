"""One HDF5 shard file: N samples, one group per sample, one chunk per stored array.

Layout (shard_version 2)::

    /                     attrs format="distill-shard", shard_version, samples=N
    /s/<k>                attrs sample_id, arrays (JSON {name: meta}; see distill.labels.layout)
                          (k = 0..N-1, the row's ``shard_index``)
    /s/<k>/<array>        one dataset, one chunk: predictor residuals of the quantised maps, packed masks,
                          uint8 confidences (distill.labels.layout), filters shuffle+compressor+fletcher32
    /s/<k>/img_<l1|r1|l2|r2>  H×W×3 uint8 RGB inputs (only with generate --store-images)

Written through ``distill.labels.atomic`` (a hidden temporary name, fsynced, ``os.replace``d, folder fsynced):
a shard at its final name is always complete, and it is never opened for writing again. Shards of another
shard_version are refused with a message (regenerate). Every byte is checksummed (LIBVER below): a
damaged shard is a DataError naming it, never a wrong value or a crash.
"""

from __future__ import annotations

import hashlib
import io
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

from distill.labels.atomic import atomic_path
from distill.labels.codec import DEFAULT_FILTERS, Filters
from distill.labels.errors import DataError, WriteError
from distill.labels.faults import fault_point
from distill.labels.layout import check_metas, decode_arrays, encode_labels, wanted
from distill.labels.schema import COMPONENTS, Labels

SHARD_FORMAT = "distill-shard"
SHARD_VERSION = 2  # 2: predictor residuals, folded/packed masks, per-sample JSON meta
IMAGE_KEYS = ("l1", "r1", "l2", "r2")
# HDF5 1.10's file format for every object: the superblock, object headers (attributes, the one-chunk index and
# its filter mask live there), groups and heaps all carry Jenkins checksums that HDF5 verifies on read, and the
# string attributes are fixed-length (variable-length ones live in the global heap, which has none). With the
# chunks' fletcher32, a changed byte anywhere is an error, never a wrong value (tests/reliability/
# test_fuzz_parsers.py). Shards written with ("earliest", "v110") have unchecksummed metadata: LabelStore checks
# their sha256 before it opens them.
LIBVER = ("v110", "v110")
HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
RDCC_NBYTES = 16 * 2**20  # > one flow chunk (375×1242×2 uint16 = 1.9 MB) and any float32 extra


@dataclass(frozen=True)
class ShardEntry:
    """One sample to write: its id, labels and (optionally) the four input images."""

    sample_id: str
    labels: Labels
    images: Mapping[str, np.ndarray] | None = None


@dataclass(frozen=True)
class ShardInfo:
    """What the manifest's shard table records about a written shard."""

    path: Path
    sha256: str
    bytes: int
    samples: int
    codec: str
    clipped: tuple[dict[str, int], ...]  # per sample: array name -> pixels clipped by quantisation


def sha256_file(path: str | Path, block: int = 4 * 2**20) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while chunk := f.read(block):
            h.update(chunk)
    return h.hexdigest()


def write_shard(path: str | Path, entries: Sequence[ShardEntry], filters: Filters = DEFAULT_FILTERS) -> ShardInfo:
    """Write ``entries`` to a new shard at ``path`` atomically; returns its ShardInfo."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    image_kw = filters.kwargs(image=True)
    clipped: list[dict[str, int]] = []
    try:
        with atomic_path(path) as tmp:
            # built in memory, then written by Python: HDF5 writing to disk itself reports a refused write late,
            # from object deallocation, as ignored exceptions with tracebacks. Each dataset is flushed once written:
            # HDF5 places a chunk in the file when the dataset is flushed or closed, and h5py closes it when the
            # Python object is freed, a moment that varied in `dask worker` processes (the same entries gave
            # other bytes); flushed, the same entries give the same bytes in every process.
            buf = io.BytesIO()
            with h5py.File(buf, "w", libver=LIBVER) as f:
                f.attrs.update(format=np.bytes_(SHARD_FORMAT), shard_version=SHARD_VERSION, samples=len(entries))
                root = f.create_group("s")
                for k, entry in enumerate(entries):
                    g = root.create_group(str(k))
                    g.attrs["sample_id"] = np.bytes_(entry.sample_id)
                    clipped.append(_write_labels(g, entry.labels, filters))
                    for key, img in (entry.images or {}).items():
                        g.create_dataset(f"img_{key}", data=np.ascontiguousarray(img, dtype=np.uint8),
                                         chunks=img.shape, **image_kw).flush()
                    fault_point("shard-write")
            tmp.write_bytes(buf.getbuffer())
        fault_point("shard-renamed")
    except WriteError:
        raise
    except OSError as e:
        raise DataError(path, f"could not write the shard ({e})") from e
    return ShardInfo(path, sha256_file(path), path.stat().st_size, len(entries), filters.name, tuple(clipped))


def _write_labels(g: h5py.Group, labels: Labels, filters: Filters) -> dict[str, int]:
    stored, clipped = encode_labels(labels, filters)
    kw = {False: filters.kwargs(), True: filters.kwargs(side=True)}
    for a in stored:
        side = not (a.name in COMPONENTS or a.name.startswith("valid_"))  # what a read may skip
        ds = g.create_dataset(a.name, data=a.data, chunks=a.data.shape, **kw[side])
        ds.attrs.update(scale=a.meta["q"][1], offset=a.meta["q"][2])  # for h5 inspectors; readers use "arrays"
        ds.flush()  # its chunk placed now, not when the object is freed (see write_shard)
    g.attrs["arrays"] = np.bytes_(json.dumps({a.name: {**a.meta, "shape": list(a.data.shape),
                                                        "stored": str(a.data.dtype)} for a in stored}))
    return clipped


# What h5py raises for a damaged file beyond OSError: a bad B-tree or heap (RuntimeError), an object it cannot
# find or type (KeyError), attribute values it cannot convert (ValueError, TypeError).
_H5_ERRORS = (OSError, KeyError, RuntimeError, ValueError, TypeError)


def checksummed_metadata(path: str | Path) -> bool:
    """Whether the HDF5 file at ``path`` has a superblock of version 2 or later (written with LIBVER), whose
    metadata HDF5 checksums; False for older shards and for anything that is not HDF5 (9 bytes read)."""
    try:
        with open(path, "rb") as f:
            head = f.read(9)
    except OSError:
        return False
    return len(head) == 9 and head[:8] == HDF5_MAGIC and head[8] >= 2


def open_shard(path: str | Path) -> h5py.File:
    """Open a shard read-only with a chunk cache large enough for one chunk; DataError if not a shard."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "shard file is missing")
    import hdf5plugin  # noqa: F401  (registers Blosc2/Zstd filters for reading)

    try:
        f = h5py.File(path, "r", rdcc_nbytes=RDCC_NBYTES, locking=False)
    except _H5_ERRORS as e:
        raise DataError(path, f"not a readable HDF5 file ({e})") from e
    try:
        fmt, version = _text(f.attrs.get("format")), int(f.attrs.get("shard_version", -1))
    except _H5_ERRORS as e:
        f.close()
        raise DataError(path, f"unreadable shard attributes ({e})") from e
    if fmt != SHARD_FORMAT:
        f.close()
        raise DataError(path, "not a distill shard (format attribute missing)")
    if version != SHARD_VERSION:
        f.close()
        raise DataError(path, f"shard format version {version} is not {SHARD_VERSION}; this version of distill "
                              "cannot read it (regenerate the labels)")
    return f


def _text(value: object) -> object:
    """A string attribute as str: shards store them as fixed-length bytes (older ones as variable-length str)."""
    return value.decode("ascii", errors="replace") if isinstance(value, bytes) else value


def _group(f: h5py.File, index: int, sample_id: str | None) -> h5py.Group:
    key = f"s/{index}"
    try:
        g = f[key] if key in f else None
        found = _text(g.attrs.get("sample_id")) if isinstance(g, h5py.Group) else None
    except _H5_ERRORS as e:
        raise DataError(f.filename, f"sample {index} is unreadable ({e})") from e
    if not isinstance(g, h5py.Group):
        raise DataError(f.filename, f"shard has no sample {index}")
    if sample_id is not None and found != sample_id:
        raise DataError(f.filename, f"sample {index} is {found!r}, manifest says {sample_id!r}")
    return g


def read_labels(f: h5py.File, index: int, sample_id: str | None = None, components: Sequence[str] | None = None,
                confidence: bool = True, extras: bool = True, quant: Mapping | None = None) -> Labels:
    """Decode sample ``index`` of an open shard back to Labels (float32 px, bool masks).

    ``components`` (subset of d1, d2, flow; None = all stored) limits what is read and decoded, with their
    masks and, if ``confidence``, their confidences; ``extras`` adds the extras. Nothing else is touched.
    ``quant`` (the manifest row's {array: [dtype, scale, offset]}) is what the sample's array table must match.
    """
    return _labels_of(f, _group(f, index, sample_id), index, components, confidence, extras, quant)


def read_sample(f: h5py.File, index: int, sample_id: str | None = None, components: Sequence[str] | None = None,
                confidence: bool = True, extras: bool = True,
                quant: Mapping | None = None) -> tuple[Labels, dict[str, np.ndarray] | None]:
    """:func:`read_labels` and :func:`read_images` of one sample through one group lookup; images None where the
    shard holds none (a training loader reads both for every sample)."""
    g = _group(f, index, sample_id)
    return (_labels_of(f, g, index, components, confidence, extras, quant),
            _images_of(g) if _has(g, "img_l1") else None)


def _has(g: h5py.Group, name: str) -> bool:
    try:
        return name in g
    except _H5_ERRORS as e:
        raise DataError(g.file.filename, f"sample {g.name} is unreadable ({e})") from e


def _labels_of(f: h5py.File, g: h5py.Group, index: int, components, confidence: bool, extras: bool,
               quant: Mapping | None = None) -> Labels:
    where = f"sample {index} ({_text(g.attrs.get('sample_id'))})"
    try:
        metas = json.loads(g.attrs["arrays"])
        check_metas(metas, dict(quant) if quant is not None else None)
    except (KeyError, ValueError, TypeError, OSError) as e:
        raise DataError(f.filename, f"{where} has no readable array table ({e})") from e
    names = wanted(metas, components, confidence, extras)  # KeyError for an unknown component name
    try:
        return decode_arrays(metas, names, lambda name: _read_dataset(g, name, metas[name]))
    except OSError as e:  # fletcher32 mismatch or a damaged chunk
        raise DataError(f.filename, f"{where} is corrupt: {e}") from e
    except (KeyError, ValueError, TypeError, RuntimeError) as e:
        raise DataError(f.filename, f"{where} does not match its array table: {e}") from e


def _dataset(g: h5py.Group, name: str) -> h5py.h5d.DatasetID:
    """Dataset ``name`` of ``g`` at the low level, once its one chunk is known to pass through every filter of a
    pipeline that ends in fletcher32: a damaged chunk index can mark filters as skipped, and a damaged pipeline
    message can drop the checksum; either would return wrong values without an error."""
    dsid = h5py.h5d.open(g.id, name.encode())
    dcpl = dsid.get_create_plist()
    if h5py.h5z.FILTER_FLETCHER32 not in [dcpl.get_filter(i)[0] for i in range(dcpl.get_nfilters())]:
        raise ValueError(f"{name} has no fletcher32 checksum")
    if dsid.get_num_chunks() != 1 or dsid.get_chunk_info(0).filter_mask != 0:
        raise ValueError(f"{name}: its chunk skips filters of its pipeline")
    return dsid


def _read_dataset(g: h5py.Group, name: str, meta: dict) -> np.ndarray:
    """The whole dataset ``name`` of ``g`` into a fresh array through h5py's low-level API: the high-level
    ``g[name]`` + ``read_direct`` path spent ~25 % of a sample read on object and selection bookkeeping."""
    dsid = _dataset(g, name)
    shape, dtype = tuple(meta["shape"]), np.dtype(meta["stored"])
    if dsid.shape != shape or dsid.dtype != dtype:  # before allocating: the table's shape is not trusted
        raise ValueError(f"{name} is {dsid.shape} {dsid.dtype}, the array table says {shape} {dtype}")
    out = np.empty(shape, dtype=dtype)
    dsid.read(h5py.h5s.ALL, h5py.h5s.ALL, out)
    return out


def has_images(f: h5py.File, index: int, sample_id: str | None = None) -> bool:
    """Whether sample ``index`` was stored with its input images (generate --store-images)."""
    return _has(_group(f, index, sample_id), "img_l1")


def read_images(f: h5py.File, index: int, sample_id: str | None = None) -> dict[str, np.ndarray]:
    """The stored l1/r1/l2/r2 images of sample ``index``; KeyError if the shard holds none."""
    g = _group(f, index, sample_id)
    if not _has(g, "img_l1"):
        raise KeyError(f"{f.filename}: shard holds no images (generate without --store-images)")
    return _images_of(g)


def _images_of(g: h5py.Group) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    for k in IMAGE_KEYS:  # the low-level read of _read_dataset: ~0.3 ms less per image than g[name][()]
        try:
            dsid = _dataset(g, f"img_{k}")
            if len(dsid.shape) != 3 or dsid.shape[2] != 3 or dsid.dtype != np.uint8 or (
                    out and dsid.shape != out["l1"].shape):
                raise ValueError(f"image {k} is {dsid.shape} {dsid.dtype}, not the H×W×3 uint8 of the others")
            out[k] = np.empty(dsid.shape, dtype=dsid.dtype)
            dsid.read(h5py.h5s.ALL, h5py.h5s.ALL, out[k])
        except _H5_ERRORS as e:  # fletcher32 mismatch, a damaged chunk or header
            sid = _text(g.attrs.get("sample_id"))
            raise DataError(g.file.filename, f"sample {sid}: image {k} is corrupt: {e}") from e
    return out


def verify_shard(path: str | Path) -> tuple[list[str], list[str]]:
    """Read every chunk of a shard (fletcher32 checked by HDF5) and every sample's array table. Returns (sample ids,
    problems)."""
    problems: list[str] = []
    ids: list[str] = []
    try:
        f = open_shard(path)
    except DataError as e:
        return ids, [str(e)]
    with f:
        try:
            n, groups = int(f.attrs.get("samples", -1)), len(f["s"])
        except _H5_ERRORS as e:
            return ids, [f"{path}: unreadable sample count ({e})"]
        if n != groups:  # checked first: a damaged count must not send the loop below through a billion samples
            return ids, [f"{path}: says it holds {n} samples but has {groups}"]
        for k in range(n):
            try:
                g = _group(f, k, None)
                ids.append(str(_text(g.attrs.get("sample_id"))))
                check_metas(json.loads(g.attrs["arrays"]))
                for name in list(g):
                    _dataset(g, name)
                    g[name][()]
            except (*_H5_ERRORS, DataError) as e:
                problems.append(f"{path}: sample {k}: {e}")
    return ids, problems
