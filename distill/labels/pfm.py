"""PFM (Portable Float Map), as FlyingThings3D stores disparity and flow (docs/training.md, FlyingThings3D).

Header ``PF`` (3 channels) or ``Pf`` (1 channel), then ``W H``, then a scale whose sign gives the
endianness (< 0: little-endian). Rows are stored bottom-to-top. Header lines may carry trailing
spaces (the Freiburg originals do), so every line is stripped.

The format has no checksum, so the reader checks what it can: the data must be exactly W·H·C floats (a
damaged size or a cut or padded file is refused) and every value finite (a flipped endianness sign turns
floats into NaN/inf patterns; FlyingThings3D's maps are finite everywhere).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from distill.labels.atomic import write_bytes_atomic
from distill.labels.errors import DataError


def _header_line(f, path: Path) -> str:
    line = f.readline(256)
    if not line.endswith(b"\n"):
        raise DataError(path, "PFM header is truncated")
    try:
        return line.decode("ascii").strip()
    except UnicodeDecodeError as e:
        raise DataError(path, "PFM header is not ASCII") from e


def read_pfm(path: str | Path) -> np.ndarray:
    """Read a PFM. Returns H×W float32 (``Pf``) or H×W×3 float32 (``PF``), top row first."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "file is missing")
    try:
        with open(path, "rb") as f:
            return _read_pfm(f, path)
    except OSError as e:
        raise DataError(path, f"cannot read ({e.strerror})") from e


def _read_pfm(f, path: Path) -> np.ndarray:
    kind = _header_line(f, path)
    if kind not in ("PF", "Pf"):
        raise DataError(path, f"not a PFM file (header {kind[:8]!r}, expected 'PF' or 'Pf')")
    dims = _header_line(f, path).split()
    # Some writers put the scale on the same line as the size; accept both layouts.
    if len(dims) == 2:
        scale_s = _header_line(f, path)
    elif len(dims) == 3:
        scale_s = dims.pop()
    else:
        raise DataError(path, f"PFM size line malformed: {' '.join(dims)[:40]!r}")
    try:
        w, h, scale = int(dims[0]), int(dims[1]), float(scale_s)
    except ValueError as e:
        raise DataError(path, "PFM size or scale is not a number") from e
    if w <= 0 or h <= 0 or not np.isfinite(scale) or scale == 0:
        raise DataError(path, f"PFM header has size {w}x{h} and scale {scale}")
    ch = 3 if kind == "PF" else 1
    dtype = np.dtype("<f4") if scale < 0 else np.dtype(">f4")
    need = w * h * ch * 4
    left = os.fstat(f.fileno()).st_size - f.tell()  # compared before reading: a forged size allocates nothing
    if left != need:
        what = "truncated" if left < need else "longer than its header says"
        raise DataError(path, f"PFM data {what}: {left} bytes, need exactly {need} for {w}x{h}x{ch}")
    arr = np.frombuffer(f.read(need), dtype=dtype).reshape(h, w, ch)
    if not np.isfinite(arr).all():
        raise DataError(path, f"PFM holds {int((~np.isfinite(arr)).sum())} NaN/inf values (corrupt, or the wrong "
                              "byte order in its scale)")
    arr = np.flipud(arr).astype(np.float32)
    return arr[..., 0] if ch == 1 else np.ascontiguousarray(arr)


def write_pfm(path: str | Path, arr: np.ndarray, little_endian: bool = True) -> None:
    """Write H×W or H×W×3 float32 as PFM (bottom-up rows, scale ±1)."""
    path = Path(path)
    arr = np.asarray(arr, dtype=np.float32)
    if arr.ndim == 2:
        kind, ch_arr = "Pf", arr[..., None]
    elif arr.ndim == 3 and arr.shape[2] == 3:
        kind, ch_arr = "PF", arr
    else:
        raise DataError(path, f"PFM holds H×W or H×W×3, got shape {arr.shape}")
    h, w = arr.shape[:2]
    dtype = "<f4" if little_endian else ">f4"
    scale = -1.0 if little_endian else 1.0
    body = np.flipud(ch_arr).astype(dtype).tobytes()
    write_bytes_atomic(path, f"{kind}\n{w} {h}\n{scale}\n".encode("ascii") + body)
