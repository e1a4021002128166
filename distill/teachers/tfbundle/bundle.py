"""Read and write TF V2 tensor bundles (``PREFIX.index`` + ``PREFIX.data-SSSSS-of-NNNNN``), no TensorFlow.

    reader = BundleReader("snapshot-200000")      # parses the index, checks block CRCs
    reader.entries["net1/features/conv1/kernel"]  # BundleEntry(dtype "float32", shape (7, 7, 3, 64), ...)
    w = reader.get("net1/features/conv1/kernel")  # np.ndarray in TF layout (HWIO), data CRC checked

Format: docs/teachers_netdef.md, tfbundle.
"""

from __future__ import annotations

import math
import mmap
import struct
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from distill.labels.atomic import atomic_path, write_bytes_atomic
from distill.labels.errors import DataError
from distill.teachers.tfbundle.crc import crc32c, mask, unmask
from distill.teachers.tfbundle.proto import (
    Entry,
    Header,
    ProtoError,
    decode_entry,
    decode_header,
    encode_entry,
    encode_header,
    read_varint,
)
from distill.teachers.tfbundle.sstable import build_table, read_table

# DataType enum → (name, little-endian numpy dtype); types.proto. 7 string and 21 variant are special.
DTYPES: dict[int, tuple[str, str | None]] = {
    1: ("float32", "<f4"), 2: ("float64", "<f8"), 3: ("int32", "<i4"), 4: ("uint8", "u1"), 5: ("int16", "<i2"),
    6: ("int8", "i1"), 7: ("string", None), 8: ("complex64", "<c8"), 9: ("int64", "<i8"), 10: ("bool", "?"),
    14: ("bfloat16", "<u2"), 17: ("uint16", "<u2"), 18: ("complex128", "<c16"), 19: ("float16", "<f2"),
    21: ("variant", None), 22: ("uint32", "<u4"), 23: ("uint64", "<u8"),
}
_ENUM = {np.dtype(v): k for k, (_, v) in DTYPES.items() if v is not None and k not in (14, 17)}
_ENUM[np.dtype("<u2")] = 17


@dataclass(frozen=True)
class BundleEntry:
    """One tensor's index entry. shape is TF's (outermost first); size in bytes; crc32c masked as stored."""

    name: str
    dtype: str
    dtype_enum: int
    shape: tuple[int, ...]
    shard_id: int
    offset: int
    size: int
    crc32c: int
    sliced: bool


def data_filename(prefix: str | Path, shard: int, num_shards: int) -> Path:
    return Path(f"{prefix}.data-{shard:05d}-of-{num_shards:05d}")


class BundleReader:
    """A parsed checkpoint; tensors are read on demand from memory-mapped shards."""

    def __init__(self, prefix: str | Path) -> None:
        prefix = str(prefix)
        for suffix in (".index", ".data-00000-of-00001"):  # accept a file path as well as the prefix
            if prefix.endswith(suffix):
                prefix = prefix[: -len(suffix)]
        self.prefix = Path(prefix)
        self.index_path = Path(prefix + ".index")
        if not self.index_path.is_file():
            raise DataError(self.index_path, "checkpoint index not found (give the prefix, e.g. .../snapshot-200000)")
        items = read_table(self.index_path)
        if not items or items[0][0] != b"":
            raise DataError(self.index_path, "first table entry is not the bundle header (key '')")
        try:
            self.header: Header = decode_header(items[0][1])
        except ProtoError as e:
            raise DataError(self.index_path, f"bundle header: {e}") from e
        if self.header.producer < 1 and self.header.min_consumer > 1:
            raise DataError(self.index_path, f"unsupported bundle version {self.header}")
        self.entries: dict[str, BundleEntry] = {}
        for key, value in items[1:]:
            name = key.decode("utf-8", errors="replace")
            try:
                e: Entry = decode_entry(value)
            except ProtoError as err:
                raise DataError(self.index_path, f"entry {name!r}: {err}") from err
            dname = DTYPES.get(e.dtype, (f"dtype{e.dtype}", None))[0]
            self.entries[name] = BundleEntry(name, dname, e.dtype, e.shape, e.shard_id, e.offset, e.size,
                                             e.crc32c, bool(e.slices))
        self._maps: dict[int, memoryview] = {}

    def __contains__(self, name: str) -> bool:
        return name in self.entries

    def names(self) -> list[str]:
        return list(self.entries)

    def _shard(self, shard: int) -> memoryview:
        if shard not in self._maps:
            path = data_filename(self.prefix, shard, max(self.header.num_shards, 1))
            if not path.is_file():
                raise DataError(path, f"data shard {shard} of {self.header.num_shards} is missing")
            with open(path, "rb") as f:
                self._maps[shard] = memoryview(mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)) \
                    if path.stat().st_size else memoryview(b"")
        return self._maps[shard]

    def raw(self, name: str, verify: bool = True) -> memoryview:
        """The tensor's exact stored bytes; ``verify`` checks the masked CRC32C."""
        e = self.entries[name]
        if e.sliced:
            raise DataError(self.index_path, f"{name}: partitioned variable (slices); not supported")
        buf = self._shard(e.shard_id)
        path = data_filename(self.prefix, e.shard_id, max(self.header.num_shards, 1))
        if e.offset < 0 or e.size < 0 or e.offset + e.size > len(buf):
            raise DataError(path, f"{name}: bytes [{e.offset}, {e.offset + e.size}) lie past the end "
                            f"({len(buf)} bytes): truncated shard?")
        data = buf[e.offset : e.offset + e.size]
        try:
            actual = _string_crc(bytes(data), e.shape) if e.dtype_enum == 7 else crc32c(data)
        except ProtoError as err:  # string lengths that do not parse
            raise DataError(path, f"{name}: {err}") from err
        if verify and unmask(e.crc32c) != actual:
            raise DataError(path, f"{name}: data checksum mismatch at offset {e.offset} (corrupt shard)")
        return data

    def get(self, name: str, verify: bool = True) -> np.ndarray:
        """The tensor as a numpy array (a copy) of its TF shape; strings as an object array of bytes."""
        e = self.entries[name]
        data = self.raw(name, verify)
        n = math.prod(e.shape)  # exact: np.prod would wrap a damaged entry's huge shape round to a small count
        if e.dtype_enum == 7:
            try:
                return _decode_strings(bytes(data), n).reshape(e.shape)
            except (ProtoError, ValueError) as err:
                raise DataError(self.index_path, f"{name}: strings do not match shape {list(e.shape)} ({err})") from err
        np_dtype = DTYPES.get(e.dtype_enum, ("", None))[1]
        if np_dtype is None:
            raise DataError(self.index_path, f"{name}: dtype {e.dtype} cannot be read as an array")
        dt = np.dtype(np_dtype)
        if self.header.endianness == 1:
            dt = dt.newbyteorder(">")
        if e.size != n * dt.itemsize:
            raise DataError(self.index_path, f"{name}: size {e.size} B does not match {e.dtype}{list(e.shape)}")
        arr = np.frombuffer(data, dtype=dt, count=n).astype(dt.newbyteorder("="))
        return arr.reshape(e.shape)

    def close(self) -> None:
        self._maps.clear()


def _string_crc(data: bytes, shape: tuple[int, ...]) -> int:
    """A DT_STRING entry's CRC chains over the lengths as uint32 LE (uint64 if huge), their 4 CRC bytes, the bytes."""
    n = math.prod(shape)
    crc, pos = 0, 0
    for _ in range(n):  # each length takes a byte at least: a damaged shape ends in "truncated varint"
        v, pos = read_varint(data, pos)
        if v >= 1 << 64:
            raise ProtoError(f"string length {v} does not fit 64 bits")
        crc = crc32c(struct.pack("<I" if v <= 0xFFFFFFFF else "<Q", v), crc)
    return crc32c(data[pos:], crc)


def _decode_strings(data: bytes, n: int) -> np.ndarray:
    lengths, pos = [], 0
    for _ in range(n):
        v, pos = read_varint(data, pos)
        lengths.append(v)
    pos += 4  # masked CRC of the lengths
    out = np.empty(n, dtype=object)
    for i, ln in enumerate(lengths):
        out[i] = data[pos : pos + ln]
        pos += ln
    return out


def read_bundle(prefix: str | Path, names: Iterable[str] | None = None) -> dict[str, np.ndarray]:
    """Read (the given) numeric tensors of a checkpoint into a name → array dict."""
    r = BundleReader(prefix)
    return {n: r.get(n) for n in (r.names() if names is None else names)}


def write_bundle(prefix: str | Path, tensors: Mapping[str, np.ndarray]) -> None:
    """Write numeric tensors as a one-shard V2 bundle, as TF 1.x Saver lays it out (sorted, no padding).

    Each file is written atomically (``distill.labels.atomic``), the data file first, so an index never names
    a data file that is not complete.
    """
    prefix = str(prefix)
    names = sorted(tensors, key=lambda s: s.encode())
    data_path, index_path = Path(prefix + ".data-00000-of-00001"), Path(prefix + ".index")
    items = [(b"", encode_header(Header(num_shards=1, producer=1)))]
    offset = 0
    with atomic_path(data_path) as tmp_data, open(tmp_data, "wb") as f:
        for name in names:
            arr = np.array(tensors[name], order="C")  # not ascontiguousarray: keeps 0-d scalars 0-d
            if arr.dtype.kind in "OUS":
                raise ValueError(f"{name}: only numeric tensors can be written")
            enum = _ENUM[arr.dtype.newbyteorder("<") if arr.dtype.byteorder != "|" else arr.dtype]
            blob = arr.astype(arr.dtype.newbyteorder("<")).tobytes()
            f.write(blob)
            entry = Entry(dtype=enum, shape=tuple(arr.shape), offset=offset, size=len(blob), crc32c=mask(crc32c(blob)))
            items.append((name.encode(), encode_entry(entry)))
            offset += len(blob)
    write_bytes_atomic(index_path, build_table(items))


__all__ = ["DTYPES", "BundleEntry", "BundleReader", "data_filename", "read_bundle", "write_bundle"]
