"""The LevelDB-style SSTable that a bundle's ``.index`` is (docs/teachers_netdef.md, tfbundle).

``read_table(path)`` returns every (key, value) in order, checking the magic and every block CRC.
``build_table(items)`` encodes a table with TF's writer rules (restart interval 16 for data blocks and 1 for
the index, 256 KiB flush estimate, shortest separators), which reproduces TF's files byte for byte.
"""

from __future__ import annotations

import struct
from pathlib import Path

from distill.labels.errors import DataError
from distill.teachers.tfbundle.crc import crc32c, mask, unmask
from distill.teachers.tfbundle.proto import ProtoError, encode_varint, read_varint

MAGIC = 0xDB4775248B80FB57
FOOTER_LEN = 48
TRAILER_LEN = 5
BLOCK_SIZE = 262144
RESTART_INTERVAL = 16


def _read_handle(buf: bytes, pos: int) -> tuple[int, int, int]:
    off, pos = read_varint(buf, pos)
    size, pos = read_varint(buf, pos)
    return off, size, pos


def _read_block(data: bytes, off: int, size: int, path: Path, what: str) -> bytes:
    end = off + size + TRAILER_LEN
    if off < 0 or end > len(data):
        raise DataError(path, f"{what} at offset {off} (size {size}) runs past the end of the file ({len(data)} bytes)")
    contents = data[off : off + size]
    ctype = data[off + size]
    (stored,) = struct.unpack_from("<I", data, off + size + 1)
    actual = crc32c(data[off : off + size + 1])
    if unmask(stored) != actual:
        raise DataError(path, f"{what} at offset {off}: block checksum mismatch (stored {stored:#010x})")
    if ctype == 1:
        raise DataError(path, f"{what} at offset {off} is Snappy-compressed; TF never writes bundle indexes "
                        "compressed (TF never compresses bundle indexes) and this reader does not decompress")
    if ctype != 0:
        raise DataError(path, f"{what} at offset {off}: unknown compression type {ctype}")
    return contents


def _block_entries(block: bytes, path: Path, what: str) -> list[tuple[bytes, bytes]]:
    if len(block) < 4:
        raise DataError(path, f"{what} is {len(block)} bytes, too short for a restart count")
    (num_restarts,) = struct.unpack_from("<I", block, len(block) - 4)
    limit = len(block) - 4 * (num_restarts + 1)
    if limit < 0:
        raise DataError(path, f"{what}: restart count {num_restarts} does not fit the block")
    out, key, pos = [], b"", 0
    try:
        while pos < limit:
            shared, pos = read_varint(block, pos, 5)
            unshared, pos = read_varint(block, pos, 5)
            vlen, pos = read_varint(block, pos, 5)
            if shared > len(key) or pos + unshared + vlen > limit:
                raise DataError(path, f"{what}: corrupt entry at byte {pos}")
            key = key[:shared] + block[pos : pos + unshared]
            pos += unshared
            out.append((key, block[pos : pos + vlen]))
            pos += vlen
    except ProtoError as e:
        raise DataError(path, f"{what}: {e}") from e
    return out


def read_table(path: str | Path) -> list[tuple[bytes, bytes]]:
    """All (key, value) pairs of the SSTable at ``path``, in file order. DataError on any corruption."""
    path = Path(path)
    data = path.read_bytes()
    if len(data) < FOOTER_LEN:
        raise DataError(path, f"{len(data)} bytes: too short to be an sstable (needs a {FOOTER_LEN}-byte footer)")
    footer = data[-FOOTER_LEN:]
    lo, hi = struct.unpack_from("<II", footer, 40)
    if (hi << 32 | lo) != MAGIC:
        raise DataError(path, "bad magic number: not a TensorFlow checkpoint .index (sstable) file")
    try:
        _, _, pos = _read_handle(footer, 0)
        ioff, isize, _ = _read_handle(footer, pos)
    except ProtoError as e:
        raise DataError(path, f"corrupt footer: {e}") from e
    index = _block_entries(_read_block(data, ioff, isize, path, "index block"), path, "index block")
    out: list[tuple[bytes, bytes]] = []
    for i, (_, handle) in enumerate(index):
        try:
            off, size, _ = _read_handle(handle, 0)
        except ProtoError as e:
            raise DataError(path, f"index entry {i}: corrupt block handle: {e}") from e
        what = f"data block {i}"
        out.extend(_block_entries(_read_block(data, off, size, path, what), path, what))
    return out


class _BlockBuilder:
    def __init__(self, restart_interval: int) -> None:
        self.interval = restart_interval
        self.reset()

    def reset(self) -> None:
        self.buf = bytearray()
        self.restarts = [0]
        self.counter = 0
        self.last = b""

    def add(self, key: bytes, value: bytes) -> None:
        shared = 0
        if self.counter < self.interval:
            n = min(len(self.last), len(key))
            while shared < n and self.last[shared] == key[shared]:
                shared += 1
        else:
            self.restarts.append(len(self.buf))
            self.counter = 0
        self.buf += encode_varint(shared) + encode_varint(len(key) - shared) + encode_varint(len(value))
        self.buf += key[shared:] + value
        self.last = key
        self.counter += 1

    def size_estimate(self) -> int:
        return len(self.buf) + 4 * len(self.restarts) + 4

    def finish(self) -> bytes:
        return bytes(self.buf) + b"".join(struct.pack("<I", r) for r in self.restarts) + struct.pack(
            "<I", len(self.restarts))

    @property
    def empty(self) -> bool:
        return not self.buf


def shortest_separator(start: bytes, limit: bytes) -> bytes:
    """LevelDB's bytewise FindShortestSeparator: a short key ≥ start and < limit."""
    n = min(len(start), len(limit))
    i = 0
    while i < n and start[i] == limit[i]:
        i += 1
    if i < n and start[i] < 0xFF and start[i] + 1 < limit[i]:
        return start[:i] + bytes([start[i] + 1])
    return start


def short_successor(key: bytes) -> bytes:
    """LevelDB's FindShortSuccessor: increment the first non-0xFF byte and truncate after it."""
    for i, b in enumerate(key):
        if b != 0xFF:
            return key[:i] + bytes([b + 1])
    return key


def build_table(items: list[tuple[bytes, bytes]]) -> bytes:
    """Encode sorted (key, value) pairs as an uncompressed SSTable, exactly as TF's TableBuilder does."""
    out = bytearray()
    data, index = _BlockBuilder(RESTART_INTERVAL), _BlockBuilder(1)
    pending: tuple[int, int] | None = None
    last = None

    def write_raw(contents: bytes) -> tuple[int, int]:
        off = len(out)
        out.extend(contents)
        out.append(0)
        out.extend(struct.pack("<I", mask(crc32c(contents + b"\x00"))))
        return off, len(contents)

    def flush() -> None:
        nonlocal pending
        if data.empty:
            return
        pending = write_raw(data.finish())
        data.reset()

    for key, value in items:
        if last is not None and key <= last:
            raise ValueError(f"keys must be strictly increasing: {key!r} after {last!r}")
        if len(key) + len(value) >= 2 * BLOCK_SIZE:
            flush()
        if pending is not None:
            index.add(shortest_separator(last, key), encode_varint(pending[0]) + encode_varint(pending[1]))
            pending = None
        data.add(key, value)
        last = key
        if data.size_estimate() >= BLOCK_SIZE:
            flush()
    flush()
    meta = write_raw(_BlockBuilder(RESTART_INTERVAL).finish())
    if pending is not None:
        index.add(short_successor(last), encode_varint(pending[0]) + encode_varint(pending[1]))
    idx = write_raw(index.finish())
    handles = b"".join(encode_varint(v) for v in (*meta, *idx))
    out.extend(handles + bytes(40 - len(handles)))
    out.extend(struct.pack("<II", MAGIC & 0xFFFFFFFF, MAGIC >> 32))
    return bytes(out)
