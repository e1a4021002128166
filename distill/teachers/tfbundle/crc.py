"""CRC32C (Castagnoli) and TF/LevelDB's masking (docs/teachers_netdef.md, tfbundle).

Uses the hardware-accelerated ``crc32c`` package when installed; a table-driven pure-Python fallback
(about 4 MB/s) keeps the reader working without it.
"""

from __future__ import annotations

_MASK_DELTA = 0xA282EAD8
_POLY = 0x82F63B78


def _table() -> list[int]:
    out = []
    for i in range(256):
        c = i
        for _ in range(8):
            c = (c >> 1) ^ _POLY if c & 1 else c >> 1
        out.append(c)
    return out


_TABLE = _table()


def crc32c_py(data: bytes, crc: int = 0) -> int:
    """Pure-Python CRC32C of ``data``, continuing from ``crc`` (0 to start)."""
    c = crc ^ 0xFFFFFFFF
    for b in data:
        c = _TABLE[(c ^ b) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


try:  # the fast path: SSE4.2 / ARM CRC instructions
    from crc32c import crc32c as _fast

    def crc32c(data: bytes | memoryview, crc: int = 0) -> int:
        """CRC32C of ``data``, continuing from ``crc``."""
        return _fast(data, crc)

except ImportError:  # pragma: no cover - exercised only without the package
    crc32c = crc32c_py  # type: ignore[assignment]


def mask(crc: int) -> int:
    """TF's masked CRC: rotate right by 15, add 0xA282EAD8 (mod 2^32)."""
    return ((((crc >> 15) | (crc << 17)) & 0xFFFFFFFF) + _MASK_DELTA) & 0xFFFFFFFF


def unmask(masked: int) -> int:
    """Inverse of :func:`mask`."""
    rot = (masked - _MASK_DELTA) & 0xFFFFFFFF
    return ((rot >> 17) | (rot << 15)) & 0xFFFFFFFF
