"""Middlebury ``.flo`` optical flow: float32 magic 202021.25, int32 W, int32 H, H×W×2 float32 (LE).

No checksum: the reader refuses what it can tell, a size that does not match the data exactly (a damaged
header, a cut or padded file) and NaN values (Middlebury marks unknown flow with 1e9, which is finite).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from distill.labels.atomic import write_bytes_atomic
from distill.labels.errors import DataError

FLO_MAGIC = np.float32(202021.25)


def read_flo(path: str | Path) -> np.ndarray:
    """Read a ``.flo`` file. Returns H×W×2 float32 (u right, v down) px."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "file is missing")
    try:
        data = path.read_bytes()
    except OSError as e:
        raise DataError(path, f"cannot read ({e.strerror})") from e
    if len(data) < 12:
        raise DataError(path, f"file too short for a .flo header ({len(data)} bytes)")
    magic = np.frombuffer(data[:4], "<f4")[0]
    if magic != FLO_MAGIC:
        raise DataError(path, f"bad .flo magic {magic!r} (expected 202021.25)")
    w, h = (int(x) for x in np.frombuffer(data[4:12], "<i4"))
    if w <= 0 or h <= 0 or w * h > 1 << 28:
        raise DataError(path, f".flo header gives an impossible size {w}x{h}")
    need = 12 + w * h * 8
    if len(data) != need:
        what = "truncated" if len(data) < need else "longer than its header says"
        raise DataError(path, f".flo data {what}: {len(data)} bytes, need exactly {need} for {w}x{h}")
    flow = np.frombuffer(data[12:], "<f4").reshape(h, w, 2).astype(np.float32)
    if np.isnan(flow).any():
        raise DataError(path, f".flo holds {int(np.isnan(flow).sum())} NaN values")
    return flow


def write_flo(path: str | Path, flow: np.ndarray) -> None:
    """Write H×W×2 float32 flow as ``.flo``."""
    path = Path(path)
    flow = np.asarray(flow, dtype="<f4")
    if flow.ndim != 3 or flow.shape[2] != 2:
        raise DataError(path, f".flo holds H×W×2, got shape {flow.shape}")
    h, w = flow.shape[:2]
    write_bytes_atomic(path, FLO_MAGIC.astype("<f4").tobytes() + np.array([w, h], "<i4").tobytes() + flow.tobytes())
