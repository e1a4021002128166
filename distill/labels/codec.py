"""How label arrays are stored in a shard: quantisation per array kind and the HDF5 filter chain.

Precision (measured in tests/labels/test_codec.py): disparities are stored as uint16 ``round(d*256)``
(error ≤ 1/512 px, range [0, 255.996] px) and flow as uint16 ``round(f*64) + 2^15`` (error ≤ 1/128 px,
range [-512, 511.98] px): KITTI PNG precision, rounded instead of truncated. Values outside the range
are clipped and counted in the manifest row. Masks are bool, confidences and [0, 1] probabilities
uint8 ``round(p*255)``, ``obj_map`` uint8 as is. Anything else stays float32 (lossless).

Before compression the uint16 maps go through a pixel predictor (``predict``/``unpredict``): the
residual against the pixel above (PNG's Up filter; ``grad-zigzag`` = left + up - upleft is measured too) in
wrap-around uint16 arithmetic (exact), biased by +128 so that small residuals of either sign have a zero high
byte for the byte-shuffle. PNG wins on size by predicting rows the same way; this is the vectorised version,
and it decodes with one vectorised add per row.

The filter chain (predictor + byte-shuffle + compressor + fletcher32) was chosen by measurement:
docs/generation.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

DISP_SCALE = 256.0
FLOW_SCALE = 64.0
FLOW_OFFSET = 32768.0
PROB_SCALE = 255.0


@dataclass(frozen=True)
class Quant:
    """Stored = round(value*scale + offset) as ``dtype``; value = (stored - offset) / scale."""

    dtype: str  # numpy dtype name of the stored array
    scale: float = 1.0
    offset: float = 0.0
    lo: float = -np.inf  # representable value range (clip bounds, in label units)
    hi: float = np.inf

    @property
    def lossless(self) -> bool:
        return self.scale == 1.0 and self.offset == 0.0


U16_DISP = Quant("uint16", DISP_SCALE, 0.0, 0.0, 65535.0 / DISP_SCALE)
U16_FLOW = Quant("uint16", FLOW_SCALE, FLOW_OFFSET, -FLOW_OFFSET / FLOW_SCALE, (65535.0 - FLOW_OFFSET) / FLOW_SCALE)
U8_PROB = Quant("uint8", PROB_SCALE, 0.0, 0.0, 1.0)
BOOL = Quant("bool")
UINT8 = Quant("uint8")
F32 = Quant("float32")


def quant_for(name: str, arr: np.ndarray) -> Quant:
    """The storage rule for the flat array ``name`` of ``Labels.arrays()``."""
    if name in ("d1", "d2"):
        return U16_DISP
    if name == "flow":
        return U16_FLOW
    if arr.dtype == np.bool_:
        return BOOL
    if arr.dtype == np.uint8:
        return UINT8
    if name.startswith("conf_") or name.startswith("extra_occlusion"):
        return U8_PROB
    return F32


def quantize(arr: np.ndarray, q: Quant, valid: np.ndarray | None = None) -> tuple[np.ndarray, int]:
    """Encode ``arr`` with ``q``. Invalid / non-finite pixels store 0 value. Returns (stored, clipped count)."""
    if q.lossless:
        return np.ascontiguousarray(arr.astype(q.dtype, copy=False)), 0
    # float32 in place (no float64 temporaries)
    a = np.array(arr, dtype=np.float32, copy=True)
    bad = ~np.isfinite(a)
    if valid is not None:
        bad |= ~(valid[..., None] if a.ndim == valid.ndim + 1 else valid)
    np.copyto(a, np.float32(0.0), where=bad)
    clipped = int(np.count_nonzero((a < q.lo) | (a > q.hi)))
    a *= np.float32(q.scale)  # exact for the power-of-two scales; round before the (integer) offset is added
    np.rint(a, out=a)
    a += np.float32(q.offset)
    info = np.iinfo(q.dtype)
    np.clip(a, info.min, info.max, out=a)
    return a.astype(q.dtype), clipped


def dequantize(stored: np.ndarray, q: Quant) -> np.ndarray:
    """Decode to the label dtype: float32 for scaled values, the stored dtype otherwise."""
    if q.lossless:
        return stored
    if q.offset and not np.log2(q.scale).is_integer():
        out = stored.astype(np.float32)
        out -= np.float32(q.offset)
        out *= np.float32(1.0 / q.scale)
        return out
    out = np.multiply(stored, np.float32(1.0 / q.scale), dtype=np.float32)  # cast and scale in one pass
    if q.offset:  # x/s - o/s == (x - o)/s exactly for a power-of-two s (the flow's 64): both sides are exact
        out -= np.float32(q.offset / q.scale)
    return out


def max_error(q: Quant) -> float:
    """Worst-case quantisation error inside the range, in label units (0 for lossless)."""
    return 0.0 if q.lossless else 0.5 / q.scale


PREDICTORS = ("none", "up", "grad-zigzag")
UP_BIAS = 128  # residuals in [-128, 127] get a zero high byte, which the byte-shuffle then compresses away


def _zigzag(r: np.ndarray) -> np.ndarray:
    s = r.view(np.int16)
    return ((s << 1) ^ (s >> 15)).view(np.uint16)  # int16 shifts wrap; >> 15 is 0 or -1


def _unzigzag_(z: np.ndarray) -> np.ndarray:
    """In place: z -> (z >> 1) ^ -(z & 1) (0 - 1 wraps to 0xFFFF)."""
    t = z & 1
    np.negative(t, out=t)
    z >>= 1
    z ^= t
    return z


def _integrate_rows_(z: np.ndarray) -> np.ndarray:
    """In place prefix sum down axis 0 (uint16, wrapping), in blocks of ~sqrt(H) rows.

    A per-row add is 5x faster than np.cumsum on that axis but costs H numpy calls; here the rows are cut into
    nb blocks of b rows: b-1 calls scan every block at once (row i of all blocks together), then nb-1 calls
    carry each block's last row into the next block, and the few rows past the last block go one by one:
    ~2·sqrt(H) calls (39 instead of 374 for a 375-row KITTI map: 2-2.5x faster, measured on the dev VM).
    """
    h = z.shape[0]
    b = max(1, math.isqrt(h))
    nb = h // b
    start = 1
    if nb > 1:
        blocks = z[: nb * b].reshape(nb, b, *z.shape[1:])
        for i in range(1, b):
            np.add(blocks[:, i], blocks[:, i - 1], out=blocks[:, i])
        for k in range(1, nb):
            np.add(blocks[k], blocks[k - 1, -1], out=blocks[k])
        start = nb * b
    for i in range(start, h):
        np.add(z[i], z[i - 1], out=z[i])
    return z


def _row_bias(shape: tuple[int, ...]) -> np.ndarray:
    """The bias that integrating ``up`` residuals accumulates on row i (i·UP_BIAS mod 2^16), broadcastable."""
    bias = ((np.arange(shape[0], dtype=np.int64) * UP_BIAS) % 65536).astype(np.uint16)
    return bias.reshape((shape[0],) + (1,) * (len(shape) - 1))


def predict(a: np.ndarray, mode: str) -> np.ndarray:
    """uint16 H×W[×C] map -> uint16 residuals of ``mode`` (a new array; exact inverse: :func:`unpredict`).

    ``up``: a - up + 128 below the first row (PNG's Up filter, biased so small residuals have a zero high
    byte); ``grad-zigzag``: zigzag(a - left - up + upleft). Wrap-around uint16 arithmetic: exact for any input.
    Channels (flow's u, v) stay interleaved: each is predicted from itself in the row above / to the left.
    """
    if mode == "none":
        return a
    if mode not in PREDICTORS:
        raise ValueError(f"unknown predictor {mode!r}")
    r = a.astype(np.uint16, copy=True)
    if mode == "up":
        r[1:] -= a[:-1]
        r[1:] += np.uint16(UP_BIAS)
        return r
    r[:, 1:] -= a[:, :-1]  # horizontal difference (wraps mod 2^16)
    r[1:] -= r[:-1].copy()  # vertical difference
    return _zigzag(r)


def unpredict(r: np.ndarray, mode: str) -> np.ndarray:
    """Inverse of :func:`predict` (uint16 in, uint16 out). Overwrites ``r`` (the reader owns its buffer)."""
    if mode == "none":
        return r
    if mode not in PREDICTORS:
        raise ValueError(f"unknown predictor {mode!r}")
    if mode == "up":
        a = _integrate_rows_(r)
        a -= _row_bias(a.shape)
        return a
    a = _integrate_rows_(_unzigzag_(r))
    np.cumsum(a, axis=1, dtype=np.uint16, out=a)  # the horizontal prefix sum: the slow part of grad
    return a


def _compressor_kwargs(compressor: str, level: int, shuffle: bool) -> dict:
    if compressor == "gzip":
        return dict(compression="gzip", compression_opts=level, shuffle=shuffle)
    if compressor == "lzf":
        return dict(compression="lzf", shuffle=shuffle)
    if compressor == "zstd":
        import hdf5plugin

        return dict(hdf5plugin.Zstd(clevel=level), shuffle=shuffle)
    if compressor.startswith("blosc2-"):  # blosc2-zstd | blosc2-lz4 | blosc2-lz4hc: Blosc2's own SIMD shuffle
        import hdf5plugin

        return dict(hdf5plugin.Blosc2(cname=compressor[7:], clevel=level, filters=hdf5plugin.Blosc2.SHUFFLE))
    if compressor != "none":
        raise ValueError(f"unknown compressor {compressor!r}")
    return {}


def _chain_name(compressor: str, level: int, shuffle: bool) -> str:
    parts = ["shuffle"] if shuffle and compressor not in ("none",) and not compressor.startswith("blosc2") else []
    parts.append(compressor if compressor in ("none", "lzf") else f"{compressor}-{level}")
    return "+".join(parts)


@dataclass(frozen=True)
class Filters:
    """HDF5 filter chains of a shard: ``name`` goes into the manifest's codec column.

    The main chain holds what every read needs (d1, d2, flow and their masks); the side chain
    (``side_compressor``, default: the main one) holds what a read may skip: confidences, extras, images.
    """

    compressor: str = "zstd"  # gzip | lzf | zstd | blosc2-zstd | blosc2-lz4 | blosc2-lz4hc | none
    level: int = 3
    shuffle: bool = True
    predictor: str = "up"  # on the uint16 d1/d2/flow maps (PREDICTORS)
    pack_masks: bool = True  # bool masks as np.packbits; disparity validity folded into value 0 when exact
    side_compressor: str = ""  # "" = same chain as the maps
    side_level: int = 3
    # Input images (generate --store-images): zstd-3 shrinks KITTI images only to 0.87x and reads them 2.4x
    # slower than fletcher32 alone (2.2 against 0.9 ms per 1242x375 image), and the loader reads 4 per sample.
    image_compressor: str = "none"
    image_level: int = 0

    @property
    def name(self) -> str:
        parts = [self.predictor] if self.predictor != "none" else []
        parts += ["packbits"] if self.pack_masks else []
        parts.append(_chain_name(self.compressor, self.level, self.shuffle))
        if self.side_compressor:
            parts.append("side:" + _chain_name(self.side_compressor, self.side_level, self.shuffle))
        parts.append("img:" + _chain_name(self.image_compressor, self.image_level, False))
        return "+".join([*parts, "fletcher32"])

    def kwargs(self, side: bool = False, image: bool = False) -> dict:
        """Keyword arguments for ``h5py.Group.create_dataset`` (``side``: the chain of skippable arrays;
        ``image``: the chain of the stored input images)."""
        if image:
            return {"fletcher32": True, **_compressor_kwargs(self.image_compressor, self.image_level, False)}
        if side and self.side_compressor:
            return {"fletcher32": True, **_compressor_kwargs(self.side_compressor, self.side_level, self.shuffle)}
        return {"fletcher32": True, **_compressor_kwargs(self.compressor, self.level, self.shuffle)}


DEFAULT_FILTERS = Filters("zstd", 3)  # measured: docs/generation.md
