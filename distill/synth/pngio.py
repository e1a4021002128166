"""Fast KITTI PNG writing for the synthetic tree: float32 encoders that give exactly the values of
distill.labels.kitti_png's (float64) ones, and per-kind PNG filter/zlib settings.

Measured on one full-size frame (docs/synth.md, 2-core VM under load): an image 12.7 ms / 758 KiB with
SUB + Huffman-only (OpenCV default: 14.6 ms, same size); a disparity 2.0 ms / 12 KiB with UP at zlib
level 1 (default: 4.3 ms / 131 KiB); a flow 13.4 ms / 172 KiB with PAETH at level 1 (default: 17.9 ms
/ 569 KiB). cv2.imencode releases the GIL, so a thread pool encodes in parallel.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from distill.labels.atomic import atomic_path
from distill.labels.errors import DataError
from distill.labels.kitti_png import DISP_SCALE, FLOW_OFFSET, FLOW_SCALE

_L, _F, _S = cv2.IMWRITE_PNG_COMPRESSION, cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_STRATEGY
PARAMS = {
    "image": [_L, 1, _F, cv2.IMWRITE_PNG_FILTER_SUB, _S, cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY],
    "disp": [_L, 1, _F, cv2.IMWRITE_PNG_FILTER_UP],
    "flow": [_L, 1, _F, cv2.IMWRITE_PNG_FILTER_PAETH],
    "obj_map": [_L, 1, _F, cv2.IMWRITE_PNG_FILTER_NONE],
}


def encode_disp(disp: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """H×W px → uint16, io_disp.h: max(d·256, 1) truncated, 0 where invalid (d·256 is exact in float32)."""
    d = np.asarray(disp, np.float32)
    ok = valid & np.isfinite(d)
    code = np.clip(np.where(ok, d, np.float32(0.0)) * np.float32(DISP_SCALE), 1.0, 65535.0).astype(np.uint16)
    return np.where(ok, code, np.uint16(0))


def encode_flow(flow: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """H×W×2 px → OpenCV-order uint16 (B = valid, G = v, R = u), io_flow.h: f·64 + 2¹⁵ truncated.

    floor(f·64) + 2¹⁵ instead of floor(f·64 + 2¹⁵): equal in exact arithmetic and exact in float32
    (the sum alone would round). Non-finite values: zero flow with B = 0.
    """
    f = np.asarray(flow, np.float32)
    finite = np.isfinite(f[..., 0]) & np.isfinite(f[..., 1])
    chans = []
    for c in (1, 0):
        e = np.floor(np.where(finite, f[..., c], np.float32(0.0)) * np.float32(FLOW_SCALE))
        chans.append(np.clip(e + np.float32(FLOW_OFFSET), 0.0, 65535.0).astype(np.uint16))
    return cv2.merge([(valid & finite).astype(np.uint16), *chans])


def write_png(path: Path, arr: np.ndarray, kind: str) -> None:
    """Encode ``arr`` (already in PNG layout: BGR / uint16 codes) with ``PARAMS[kind]`` and write it
    atomically (``distill.labels.atomic``), so a crash never leaves a half-written PNG.

    Without fsync: a sequence writes about 190 PNGs, and an fsync each (≈ 3 ms) would add a third to the
    synthesis time; the tree is complete only once SYNTH.json, written last and fsynced, exists."""
    ok, enc = cv2.imencode(".png", arr, PARAMS[kind])
    if not ok:
        raise DataError(path, "OpenCV could not encode the array as PNG")
    with atomic_path(path, fsync=False) as tmp:
        tmp.write_bytes(enc.data)


def write_image(path: Path, rgb: np.ndarray) -> None:
    write_png(path, cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), "image")


def write_disp(path: Path, disp: np.ndarray, valid: np.ndarray) -> None:
    write_png(path, encode_disp(disp, valid), "disp")


def write_flow(path: Path, flow: np.ndarray, valid: np.ndarray) -> None:
    write_png(path, encode_flow(flow, valid), "flow")


def write_obj_map(path: Path, obj: np.ndarray) -> None:
    write_png(path, np.ascontiguousarray(obj, dtype=np.uint8), "obj_map")
