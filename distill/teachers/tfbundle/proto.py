"""A tiny protobuf wire-format codec for BundleHeaderProto / BundleEntryProto (docs/teachers_netdef.md, tfbundle).

No protobuf dependency: varints (unsigned LEB128), tags ``(field << 3) | wire_type`` and the wire types
0 (varint), 1 (64-bit), 2 (length-delimited), 5 (32-bit). proto3 omits default values, so every missing
field reads as 0; unknown fields are skipped by their wire type.
"""

from __future__ import annotations

import struct
from collections.abc import Iterator
from dataclasses import dataclass, field


class ProtoError(ValueError):
    """Malformed protobuf bytes (truncated varint, bad wire type, ...)."""


def read_varint(buf: bytes | memoryview, pos: int, max_bytes: int = 10) -> tuple[int, int]:
    """Decode an unsigned LEB128 varint at ``pos``; returns (value, new_pos)."""
    value = shift = 0
    for i in range(max_bytes):
        if pos + i >= len(buf):
            raise ProtoError("truncated varint")
        b = buf[pos + i]
        value |= (b & 0x7F) << shift
        if not b & 0x80:
            return value, pos + i + 1
        shift += 7
    raise ProtoError(f"varint longer than {max_bytes} bytes")


def encode_varint(value: int) -> bytes:
    """Unsigned LEB128; negative int64 values are sign-extended to 10 bytes as protobuf does."""
    if value < 0:
        value &= (1 << 64) - 1
    out = bytearray()
    while True:
        b = value & 0x7F
        value >>= 7
        if value:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def iter_fields(buf: bytes | memoryview) -> Iterator[tuple[int, int, int | bytes]]:
    """Yield (field_number, wire_type, value): int for wire types 0/1/5, bytes for 2."""
    pos, end = 0, len(buf)
    while pos < end:
        tag, pos = read_varint(buf, pos)
        num, wire = tag >> 3, tag & 7
        if wire == 0:
            val, pos = read_varint(buf, pos)
        elif wire == 1:
            if pos + 8 > end:
                raise ProtoError("truncated fixed64")
            (val,) = struct.unpack_from("<Q", buf, pos)
            pos += 8
        elif wire == 2:
            n, pos = read_varint(buf, pos)
            if pos + n > end:
                raise ProtoError("truncated length-delimited field")
            val = bytes(buf[pos : pos + n])
            pos += n
        elif wire == 5:
            if pos + 4 > end:
                raise ProtoError("truncated fixed32")
            (val,) = struct.unpack_from("<I", buf, pos)
            pos += 4
        else:
            raise ProtoError(f"unsupported wire type {wire} (field {num})")
        yield num, wire, val


def _signed64(v: int) -> int:
    return v - (1 << 64) if v >= 1 << 63 else v


def _typed(num: int, wire: int, val: int | bytes, want: int, what: str) -> int | bytes:
    """``val`` of a known field, once its wire type is the one the proto declares (ProtoError otherwise):
    a damaged entry must not hand an int where bytes are parsed, or bytes where an int is."""
    if wire != want:
        raise ProtoError(f"{what} (field {num}) has wire type {wire}, expected {want}")
    return val


@dataclass(frozen=True)
class Header:
    """BundleHeaderProto: num_shards #1, endianness #2 (0 LITTLE, 1 BIG), version #3 {producer #1, ...}."""

    num_shards: int = 0
    endianness: int = 0
    producer: int = 0
    min_consumer: int = 0
    bad_consumers: tuple[int, ...] = ()


@dataclass(frozen=True)
class Entry:
    """BundleEntryProto: dtype #1, shape #2, shard_id #3, offset #4, size #5, crc32c #6 (masked), slices #7."""

    dtype: int = 0
    shape: tuple[int, ...] = ()
    shard_id: int = 0
    offset: int = 0
    size: int = 0
    crc32c: int = 0
    slices: tuple[bytes, ...] = field(default=())


def decode_header(buf: bytes) -> Header:
    kw: dict = {}
    for num, wire, val in iter_fields(buf):
        if num == 1:
            kw["num_shards"] = _typed(num, wire, val, 0, "num_shards")
        elif num == 2:
            kw["endianness"] = _typed(num, wire, val, 0, "endianness")
        elif num == 3:
            bad = []
            for vnum, vwire, vval in iter_fields(_typed(num, wire, val, 2, "version")):  # type: ignore[arg-type]
                if vnum == 1:
                    kw["producer"] = _signed64(_typed(vnum, vwire, vval, 0, "producer"))  # type: ignore[arg-type]
                elif vnum == 2:
                    kw["min_consumer"] = _signed64(_typed(vnum, vwire, vval, 0, "min_consumer"))  # type: ignore[arg-type]
                elif vnum == 3:
                    if vwire == 2:  # packed repeated
                        p = 0
                        while p < len(vval):  # type: ignore[arg-type]
                            v, p = read_varint(vval, p)  # type: ignore[arg-type]
                            bad.append(v)
                    else:
                        bad.append(_typed(vnum, vwire, vval, 0, "bad_consumers"))
            kw["bad_consumers"] = tuple(bad)
    return Header(**kw)


def _decode_shape(buf: bytes) -> tuple[int, ...]:
    dims = []
    for num, wire, val in iter_fields(buf):
        if num == 2:
            size = 0
            for dnum, dwire, dval in iter_fields(_typed(num, wire, val, 2, "dim")):  # type: ignore[arg-type]
                if dnum == 1:
                    size = _signed64(_typed(dnum, dwire, dval, 0, "dim size"))  # type: ignore[arg-type]
            if size < 0:
                raise ProtoError(f"shape has a negative dimension {size}")
            dims.append(size)
        elif num == 3 and _typed(num, wire, val, 0, "unknown_rank"):
            raise ProtoError("shape has unknown rank")
    return tuple(dims)


# BundleEntryProto field -> (name, wire type): varints, the shape message, the fixed32 crc, the slice messages
_ENTRY_FIELDS = {1: ("dtype", 0), 2: ("shape", 2), 3: ("shard_id", 0), 4: ("offset", 0), 5: ("size", 0),
                 6: ("crc32c", 5), 7: ("slices", 2)}


def decode_entry(buf: bytes) -> Entry:
    kw: dict = {}
    slices = []
    for num, wire, val in iter_fields(buf):
        if num not in _ENTRY_FIELDS:
            continue
        name, want = _ENTRY_FIELDS[num]
        val = _typed(num, wire, val, want, name)
        if name == "shape":
            kw["shape"] = _decode_shape(val)  # type: ignore[arg-type]
        elif name == "slices":
            slices.append(val)
        elif name in ("offset", "size"):
            kw[name] = _signed64(val)  # type: ignore[arg-type]
        else:
            kw[name] = val
    return Entry(**kw, slices=tuple(slices))


def _field(num: int, wire: int, payload: bytes) -> bytes:
    return encode_varint(num << 3 | wire) + payload


def _ld(num: int, data: bytes) -> bytes:
    return _field(num, 2, encode_varint(len(data)) + data)


def encode_header(h: Header) -> bytes:
    """As TF writes it (zero fields omitted): num_shards 1, LITTLE, producer 1 → ``08 01 1a 02 08 01``."""
    out = b""
    if h.num_shards:
        out += _field(1, 0, encode_varint(h.num_shards))
    if h.endianness:
        out += _field(2, 0, encode_varint(h.endianness))
    ver = b""
    if h.producer:
        ver += _field(1, 0, encode_varint(h.producer))
    if h.min_consumer:
        ver += _field(2, 0, encode_varint(h.min_consumer))
    for b in h.bad_consumers:
        ver += _field(3, 0, encode_varint(b))
    return out + _ld(3, ver)


def encode_entry(e: Entry) -> bytes:
    """BundleEntryProto bytes; the shape is always written (empty for scalars), zero fields omitted."""
    shape = b"".join(_ld(2, _field(1, 0, encode_varint(d)) if d else b"") for d in e.shape)
    out = b""
    if e.dtype:
        out += _field(1, 0, encode_varint(e.dtype))
    out += _ld(2, shape)
    if e.shard_id:
        out += _field(3, 0, encode_varint(e.shard_id))
    if e.offset:
        out += _field(4, 0, encode_varint(e.offset))
    if e.size:
        out += _field(5, 0, encode_varint(e.size))
    if e.crc32c:
        out += _field(6, 5, struct.pack("<I", e.crc32c))
    return out
