"""KITTI 2015 PNG codecs: images, disparity, flow and obj_map (devkit io_disp.h / io_flow.h).

Always OpenCV with ``IMREAD_UNCHANGED``: Pillow opens 16-bit RGB PNGs as 8-bit ``RGB`` and silently
truncates flow (the devkit's 16-bit PNGs: disparity value/256 px, flow (value − 2^15)/64). Images come back RGB
(docs/design.md), not OpenCV's BGR.
"""

from __future__ import annotations

import os
import sys
import tempfile
import threading
import zlib
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np

from distill.labels.atomic import write_bytes_atomic
from distill.labels.errors import DataError

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
FLOW_OFFSET = 32768.0  # 2**15: zero flow
FLOW_SCALE = 64.0  # 1/64 px
DISP_SCALE = 256.0  # 1/256 px


def _read_png(path: str | Path) -> np.ndarray:
    """Read a PNG with every bit intact, or raise DataError naming the file."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "file is missing")
    # Header and tail first: a zero-byte, non-PNG or truncated file gets its own message, and a file cut
    # short is never taken for a whole one (some libpng builds decode a PNG that lacks IEND).
    w, h, depth, colour = png_info(path)
    buf = np.fromfile(path, dtype=np.uint8)
    _check_claimed_size(path, w, h, depth, colour, buf.size)
    said: list[str] = []
    try:
        with c_stderr_lines(said):  # libpng writes its reasons to fd 2 itself: they go into the message instead
            img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
    except cv2.error as e:  # e.g. a size past OpenCV's limit: an assertion, not a None
        raise DataError(path, f"PNG could not be decoded ({str(e).strip().splitlines()[-1]})") from e
    if img is None:
        reason = "; ".join(line for line in said if "libpng" in line) or "corrupt image data"
        raise DataError(path, f"PNG could not be decoded ({reason})")
    if img.shape[:2] != (h, w):
        raise DataError(path, f"PNG decoded to {img.shape[1]}x{img.shape[0]}, its header says {w}x{h}")
    return img


_FD2 = threading.Lock()  # one redirection of fd 2 at a time in this process


@contextmanager
def c_stderr_lines(into: list[str]):
    """Collect what C code (libpng inside OpenCV) writes to file descriptor 2 meanwhile into ``into``: its
    "libpng error"/"libpng warning" lines; any other line written meanwhile is passed on to stderr as it was.

    fd 2 points at a temporary file for the duration, under a process-wide lock (so it nests with no other
    redirection); Python's sys.stderr is flushed first so nothing of it is caught.
    """
    with _FD2:
        sys.stderr.flush()
        try:
            tmp = tempfile.TemporaryFile()
        except OSError:  # no room for the file: decode uncaptured
            yield into
            return
        try:
            saved = os.dup(2)
        except OSError:  # no fd 2 (a daemon's closed stderr): nothing to keep libpng off
            tmp.close()
            yield into
            return
        with tmp:
            os.dup2(tmp.fileno(), 2)
            try:
                yield into
            finally:
                os.dup2(saved, 2)
                os.close(saved)
                tmp.seek(0)
                lines = tmp.read().decode(errors="replace").splitlines()
        for line in lines:
            if "libpng" in line:
                into.append(line.strip())
            else:
                os.write(2, (line + "\n").encode())


_CHANNELS = {"gray": 1, "RGB": 3, "palette": 1, "gray+alpha": 2, "RGBA": 4}
DEFLATE_MAX_RATIO = 1032  # zlib's deflate never packs more than 1032 bytes into one


def _check_claimed_size(path: Path, w: int, h: int, depth: int, colour: str, size: int) -> None:
    """DataError when the header claims more pixels than the file's bytes can hold even at deflate's best ratio:
    a forged or damaged IHDR must not make the decoder allocate gigabytes for a small file."""
    if w == 0 or h == 0:
        raise DataError(path, f"PNG header gives an empty image ({w}x{h})")
    raw = h * (1 + (w * _CHANNELS.get(colour, 4) * max(depth, 1) + 7) // 8)  # each row: a filter byte + pixels
    if raw > DEFLATE_MAX_RATIO * size + 4096:
        raise DataError(path, f"PNG header claims {w}x{h} pixels, more than its {size} bytes can hold")


def _write_png(path: str | Path, arr: np.ndarray) -> None:
    """Encode then write via a temporary name, so a crash never leaves a half-written PNG."""
    path = Path(path)
    ok, enc = cv2.imencode(".png", arr)
    if not ok:
        raise DataError(path, "OpenCV could not encode the array as PNG")
    write_bytes_atomic(path, enc.tobytes())


def read_image(path: str | Path) -> np.ndarray:
    """Read an 8-bit colour image. Returns H×W×3 uint8 RGB."""
    img = _read_png(path)
    if img.dtype != np.uint8:
        raise DataError(path, f"expected an 8-bit image, found {img.dtype}")
    if img.ndim == 2:
        raise DataError(path, "expected a 3-channel colour image, found 1 channel (grayscale)")
    if img.shape[2] == 4:
        img = img[..., :3]
    if img.shape[2] != 3:
        raise DataError(path, f"expected 3 channels, found {img.shape[2]}")
    return np.ascontiguousarray(img[..., ::-1])


def write_image(path: str | Path, rgb: np.ndarray) -> None:
    """Write H×W×3 uint8 RGB as PNG."""
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise DataError(path, f"image must be H×W×3 uint8, got {rgb.shape} {rgb.dtype}")
    _write_png(path, np.ascontiguousarray(rgb[..., ::-1]))


def decode_disp(raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """uint16 PNG values → (disparity H×W float32 px, valid H×W bool); invalid pixels hold 0."""
    return raw.astype(np.float32) / np.float32(DISP_SCALE), raw > 0


def encode_disp(disp: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """Disparity px → uint16 as io_disp.h: ``max(d*256, 1)`` truncated, 0 where invalid.

    A valid value is never written as 0 (it would read back as missing).
    """
    disp = np.asarray(disp, dtype=np.float64)
    if valid is None:
        valid = np.isfinite(disp) & (disp >= 0)
    valid = valid & np.isfinite(disp)
    enc = np.clip(np.where(valid, disp, 0.0) * DISP_SCALE, 1.0, 65535.0).astype(np.uint16)
    enc[~valid] = 0
    return enc


def read_disp_png(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a KITTI disparity PNG. Returns (D H×W float32 px, valid H×W bool)."""
    raw = _read_png(path)
    if raw.ndim != 2:
        raise DataError(path, f"disparity PNG must have 1 channel, found {raw.shape[2]}")
    if raw.dtype != np.uint16:
        raise DataError(path, f"disparity PNG must be 16-bit, found {raw.dtype} (8-bit)")
    return decode_disp(raw)


def write_disp_png(path: str | Path, disp: np.ndarray, valid: np.ndarray | None = None) -> None:
    """Write H×W disparity (px) as a KITTI uint16 PNG; ``valid`` defaults to finite, ≥ 0."""
    if np.ndim(disp) != 2:
        raise DataError(path, f"disparity must be H×W, got shape {np.shape(disp)}")
    _write_png(path, encode_disp(disp, valid))


def decode_flow(raw_bgr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV-order uint16 (B=valid, G=v, R=u) → (flow H×W×2 float32 (u, v) px, valid H×W bool).

    u and v are decoded everywhere (the official GT stores 32768, i.e. 0, where invalid);
    validity comes from the valid channel alone.
    """
    valid = raw_bgr[..., 0] > 0
    u = (raw_bgr[..., 2].astype(np.float32) - np.float32(FLOW_OFFSET)) / np.float32(FLOW_SCALE)
    v = (raw_bgr[..., 1].astype(np.float32) - np.float32(FLOW_OFFSET)) / np.float32(FLOW_SCALE)
    return np.stack([u, v], axis=-1), valid


def encode_flow(flow: np.ndarray, valid: np.ndarray | None = None) -> np.ndarray:
    """(u, v) px → OpenCV-order uint16 as io_flow.h: ``clamp(f*64 + 2^15)`` truncated, B = valid.

    Non-finite values are written as zero flow (32768) with B = 0, like the official GT.
    """
    flow = np.asarray(flow, dtype=np.float64)
    finite = np.isfinite(flow).all(axis=-1)
    if valid is None:
        valid = finite
    valid = valid & finite
    f = np.where(finite[..., None], flow, 0.0)
    enc = np.clip(f * FLOW_SCALE + FLOW_OFFSET, 0.0, 65535.0).astype(np.uint16)
    return np.dstack([valid.astype(np.uint16), enc[..., 1], enc[..., 0]])


def read_flow_png(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read a KITTI flow PNG. Returns (F H×W×2 float32 (u right, v down) px, valid H×W bool)."""
    raw = _read_png(path)
    if raw.ndim != 3 or raw.shape[2] != 3:
        ch = 1 if raw.ndim == 2 else raw.shape[2]
        raise DataError(path, f"flow PNG must have 3 channels (u, v, valid), found {ch}")
    if raw.dtype != np.uint16:
        raise DataError(path, f"flow PNG must be 16-bit, found {raw.dtype} (8-bit)")
    return decode_flow(raw)


def write_flow_png(path: str | Path, flow: np.ndarray, valid: np.ndarray | None = None) -> None:
    """Write H×W×2 flow (px) as a KITTI 16-bit 3-channel PNG."""
    if np.ndim(flow) != 3 or np.shape(flow)[2] != 2:
        raise DataError(path, f"flow must be H×W×2, got shape {np.shape(flow)}")
    _write_png(path, encode_flow(flow, valid))


def read_obj_map(path: str | Path) -> np.ndarray:
    """Read an obj_map PNG. Returns H×W uint8 (0 background, > 0 foreground object id)."""
    raw = _read_png(path)
    if raw.ndim != 2:
        raise DataError(path, f"obj_map must be 1-channel gray, found {raw.shape[2]} channels")
    if raw.dtype != np.uint8:
        raise DataError(path, f"obj_map must be 8-bit, found {raw.dtype}")
    return raw


def write_obj_map(path: str | Path, obj: np.ndarray) -> None:
    """Write H×W uint8 object ids (0 = background) as an 8-bit gray PNG."""
    if obj.ndim != 2:
        raise DataError(path, f"obj_map must be H×W, got shape {obj.shape}")
    _write_png(path, np.asarray(obj, dtype=np.uint8))


def png_size(path: str | Path) -> tuple[int, int]:
    """(width, height) from the IHDR chunk, without decoding. Raises DataError if not a PNG."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(24)
    except OSError as e:
        raise DataError(path, f"cannot read: {e.strerror}") from e
    if len(head) == 0:
        raise DataError(path, "file is empty (0 bytes)")
    if head[:8] != PNG_MAGIC or head[12:16] != b"IHDR":
        raise DataError(path, "not a PNG file (bad signature)")
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


PNG_IEND = b"\x00\x00\x00\x00IEND\xaeB`\x82"  # the 12-byte end chunk every complete PNG finishes with
_COLOR_TYPES = {0: "gray", 2: "RGB", 3: "palette", 4: "gray+alpha", 6: "RGBA"}


def png_info(path: str | Path) -> tuple[int, int, int, str]:
    """(width, height, bit depth, colour type name) from IHDR, plus a check that the file ends in IEND.

    Reads 26 bytes at the head and 12 at the tail: cheap enough to check every file of a 10,000-file
    tree, and it catches zero-byte, non-PNG and truncated files (a cut file loses its IEND chunk).
    Raises DataError naming the file and the problem.
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            head = f.read(26)
            size = f.seek(0, os.SEEK_END)
            f.seek(max(size - 12, 0))
            tail = f.read(12)
    except OSError as e:
        raise DataError(path, f"cannot read: {e.strerror}") from e
    if size == 0:
        raise DataError(path, "file is empty (0 bytes)")
    if head[:8] != PNG_MAGIC or head[12:16] != b"IHDR":
        raise DataError(path, "not a PNG file (bad signature)")
    if len(head) < 26 or tail != PNG_IEND:
        raise DataError(path, f"PNG is truncated ({size} bytes, no IEND chunk at the end)")
    w, h = int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")
    return w, h, head[24], _COLOR_TYPES.get(head[25], f"colour type {head[25]}")


def png_data_problem(path: str | Path) -> str | None:
    """Why the image data of the PNG at ``path`` is corrupt (None when it is whole), without decoding pixels and
    without libpng: every chunk's CRC, then the IDAT stream inflated to exactly the bytes IHDR implies.

    Costs one read and one inflate of the file (a few ms for a KITTI frame), so `distill splits` can check every
    image of a tree. A file png_info already refuses gets its message too.
    """
    try:
        w, h, depth, colour = png_info(path)
        data = Path(path).read_bytes()
    except DataError as e:
        return e.problem
    except OSError as e:
        return f"cannot read: {e.strerror}"
    pos, idat, interlaced = 8, zlib.decompressobj(), False
    raw = 0
    limit = h * (1 + (w * _CHANNELS.get(colour, 4) * max(depth, 1) + 7) // 8)  # each row: a filter byte + pixels
    cap = 2 * limit + 1024  # Adam7's seven passes hold a few more filter bytes than the plain rows
    while pos + 12 <= len(data):
        n = int.from_bytes(data[pos:pos + 4], "big")
        kind = data[pos + 4:pos + 8]
        body = data[pos + 8:pos + 8 + n]
        if len(body) != n or pos + 12 + n > len(data):
            return f"PNG chunk {kind.decode('latin-1')!r} runs past the end of the file"
        if zlib.crc32(kind + body) != int.from_bytes(data[pos + 8 + n:pos + 12 + n], "big"):
            return f"PNG chunk {kind.decode('latin-1')!r} at byte {pos} fails its CRC (corrupt image data)"
        if kind == b"IHDR":
            interlaced = len(body) == 13 and body[12] == 1
        elif kind == b"IDAT":
            try:
                raw += len(idat.decompress(body, cap + 1 - raw))
            except zlib.error as e:
                return f"PNG image data does not inflate ({e}) (corrupt image data)"
            if raw > (cap if interlaced else limit):
                return f"PNG image data inflates past the {limit} bytes its {w}x{h} header implies"
        elif kind == b"IEND":
            break
        pos += 12 + n
    if not idat.eof:
        return "PNG image data ends before its zlib stream does (corrupt image data)"
    if raw != limit and not interlaced:  # Adam7 rows are shorter and more: the stream's end suffices there
        return f"PNG image data inflates to {raw} bytes, its {w}x{h} header implies {limit} (corrupt image data)"
    return None
