"""Training augmentation exactly as the official code's filter chain (specs/dwarf.md §3.2–3.3).

Order: REFLECT-pad every tensor (GT included) to ``pad_to`` → one shared random crop → colour
(probability p, each image its own gamma, multiplicative brightness, per-channel factors, clip) →
zoom (probability 0.5, one s ~ U[1, 1.8] for all tensors: AREA resize, disparities × width ratio,
flow × (w, h) ratios, centre crop back). All randomness comes from the ``rng`` passed in, so a
sample is a pure function of (seed, epoch, position).

Arrays are H×W×C float32 numpy: images in [0, 1]; labels in positive px; masks 0/1 float that
become fractional under AREA zoom (still valid where > 0, as the official masks test ``!= 0``).
"""

from __future__ import annotations

import cv2
import numpy as np

from students.stages import Augment

IMAGES = ("l1", "r1", "l2", "r2")
# channel layout of the stacked tensor: 4 images, d1, d2, flow u v, masks d1 d2 flow
_SLICES = {"l1": slice(0, 3), "r1": slice(3, 6), "l2": slice(6, 9), "r2": slice(9, 12), "d1": slice(12, 13),
           "d2": slice(13, 14), "flow": slice(14, 16), "m_d1": slice(16, 17), "m_d2": slice(17, 18),
           "m_flow": slice(18, 19)}


def stack(images: dict[str, np.ndarray], d1, d2, flow, m_d1, m_d2, m_flow) -> np.ndarray:
    """One H×W×19 float32 array (uint8 images → [0, 1]; invalid label pixels set to 0 as KITTI stores them)."""
    h, w = images["l1"].shape[:2]
    out = np.empty((h, w, 19), np.float32)
    for k in IMAGES:
        out[..., _SLICES[k]] = images[k].astype(np.float32) * np.float32(1 / 255)
    out[..., 12] = np.where(m_d1, d1, 0)
    out[..., 13] = np.where(m_d2, d2, 0)
    out[..., 14:16] = np.where(m_flow[..., None], flow, 0)
    out[..., 16], out[..., 17], out[..., 18] = m_d1, m_d2, m_flow
    return out


def unstack(x: np.ndarray) -> dict[str, np.ndarray]:
    """Named H×W×c views of a stacked array (masks returned as bool ``valid_*``)."""
    out = {k: x[..., s] for k, s in _SLICES.items() if not k.startswith("m_")}
    for c in ("d1", "d2", "flow"):
        out[f"valid_{c}"] = x[..., _SLICES[f"m_{c}"]][..., 0] > 0
    return out


def pad_reflect(x: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """REFLECT-pad to at least (W, H), centred (top/left get the floor half, as the Padder)."""
    h, w = x.shape[:2]
    ph, pw = max(size[1] - h, 0), max(size[0] - w, 0)
    if not ph and not pw:
        return x
    return np.pad(x, ((ph // 2, ph - ph // 2), (pw // 2, pw - pw // 2), (0, 0)), mode="reflect")


def random_crop(x: np.ndarray, size: tuple[int, int], rng: np.random.Generator) -> np.ndarray:
    """One crop window (W, H) shared by all channels (tf.random_crop on the concatenated tensors)."""
    h, w = x.shape[:2]
    cw, ch = size
    if h < ch or w < cw:
        raise ValueError(f"cannot crop {cw}x{ch} from {w}x{h}; pad_to must be at least the crop")
    y0 = int(rng.integers(0, h - ch + 1))
    x0 = int(rng.integers(0, w - cw + 1))
    return x[y0:y0 + ch, x0:x0 + cw]


def color(x: np.ndarray, cfg: Augment, rng: np.random.Generator) -> np.ndarray:
    """With probability p, each of the 4 images draws gamma, brightness (×) and 3 channel factors."""
    if rng.random() >= cfg.color_p:
        return x
    x = x.copy()
    for k in IMAGES:
        gamma = rng.uniform(*cfg.gamma)
        bright = rng.uniform(*cfg.brightness)
        chan = rng.uniform(*cfg.channel, size=3).astype(np.float32)
        img = np.power(x[..., _SLICES[k]], np.float32(gamma)) * np.float32(bright) * chan
        x[..., _SLICES[k]] = np.clip(img, 0.0, 1.0)
    return x


def zoom(x: np.ndarray, cfg: Augment, rng: np.random.Generator) -> np.ndarray:
    """With probability p, AREA-resize everything by one s, rescale disparities/flow, centre-crop back."""
    if rng.random() >= cfg.zoom_p:
        return x
    s = rng.uniform(*cfg.zoom)
    h, w = x.shape[:2]
    nh, nw = int(s * h), int(s * w)
    if (nh, nw) == (h, w):
        return x
    # cv2.resize handles at most 4 channels per call for some paths; resize in groups of 4, and keep only the
    # centre window of each group (no full-size concatenation: the zoomed stack is up to 3.2× the crop)
    y0, x0 = (nh - h) // 2, (nw - w) // 2
    out = np.empty_like(x)
    for i in range(0, x.shape[2], 4):
        part = cv2.resize(x[..., i:i + 4], (nw, nh), interpolation=cv2.INTER_AREA)
        out[..., i:i + 4] = (part if part.ndim == 3 else part[..., None])[y0:y0 + h, x0:x0 + w]
    wr, hr = np.float32(nw / w), np.float32(nh / h)
    out[..., 12:14] *= wr
    out[..., 14] *= wr
    out[..., 15] *= hr
    return out


def augment(x: np.ndarray, cfg: Augment, rng: np.random.Generator) -> np.ndarray:
    """The full chain on a stacked H×W×19 array; returns crop-sized H×W×19."""
    x = pad_reflect(x, cfg.pad_to)
    x = random_crop(x, cfg.crop, rng)
    x = color(x, cfg, rng)
    return np.ascontiguousarray(zoom(x, cfg, rng))


def center(x: np.ndarray, cfg: Augment) -> np.ndarray:
    """No randomness: pad and centre-crop to the crop size (for previews and tests)."""
    x = pad_reflect(x, cfg.crop)
    h, w = x.shape[:2]
    y0, x0 = (h - cfg.crop[1]) // 2, (w - cfg.crop[0]) // 2
    return np.ascontiguousarray(x[y0:y0 + cfg.crop[1], x0:x0 + cfg.crop[0]])


def _reflect_index(idx: np.ndarray, n: int) -> np.ndarray:
    """Source index of padded positions ``idx`` (relative to the array start) under numpy's 'reflect' padding."""
    if n == 1:
        return np.zeros_like(idx)
    period = 2 * n - 2
    i = np.mod(idx, period)
    return np.where(i >= n, period - i, i)


_IDENTITY = np.repeat((np.arange(256, dtype=np.float32) * np.float32(1 / 255))[:, None], 3, axis=1)


def _window(start: int, size: int, n: int) -> slice | np.ndarray:
    """Rows (or columns) start … start+size−1 of a reflect-padded axis of length n: a slice when no padding is hit."""
    if start >= 0 and start + size <= n:
        return slice(start, start + size)
    return _reflect_index(np.arange(start, start + size), n)


def _color_luts(cfg: Augment, rng: np.random.Generator) -> list[np.ndarray | None]:
    """Per image a 256×3 float32 table of :func:`color`'s result for every uint8 value, drawn in its rng order."""
    if rng.random() >= cfg.color_p:
        return [None] * len(IMAGES)
    base = np.arange(256, dtype=np.float32) * np.float32(1 / 255)
    luts = []
    for _ in IMAGES:
        gamma = rng.uniform(*cfg.gamma)
        bright = rng.uniform(*cfg.brightness)
        chan = rng.uniform(*cfg.channel, size=3).astype(np.float32)
        luts.append(np.clip(np.power(base, np.float32(gamma))[:, None] * np.float32(bright) * chan, 0.0, 1.0))
    return luts


def augment_sample(images: dict[str, np.ndarray], d1, d2, flow, m_d1, m_d2, m_flow, cfg: Augment,
                   rng: np.random.Generator) -> np.ndarray:
    """``augment(stack(...), cfg, rng)`` with the same rng draws and the same values, several times faster.

    Why: the pad → crop → colour steps only touch the crop window, so they run on it alone: the crop is
    gathered straight from the unpadded arrays through reflect indices (no padded float copy), and the
    colour chain becomes a uint8 → float32 lookup table per image (the same float32 operations on the
    256 possible values). Only the zoom runs on the stacked float32 crop, as before.
    """
    h, w = images["l1"].shape[:2]
    ph, pw = max(cfg.pad_to[1] - h, 0), max(cfg.pad_to[0] - w, 0)
    hp, wp = h + ph, w + pw
    cw, ch = cfg.crop
    if hp < ch or wp < cw:
        raise ValueError(f"cannot crop {cw}x{ch} from {wp}x{hp}; pad_to must be at least the crop")
    y0 = int(rng.integers(0, hp - ch + 1))
    x0 = int(rng.integers(0, wp - cw + 1))
    win = (_window(y0 - ph // 2, ch, h), _window(x0 - pw // 2, cw, w))
    if isinstance(win[0], np.ndarray) or isinstance(win[1], np.ndarray):
        win = np.ix_(np.arange(h)[win[0]], np.arange(w)[win[1]])
    luts = _color_luts(cfg, rng)
    out = np.empty((ch, cw, 19), np.float32)
    for k, lut in zip(IMAGES, luts, strict=True):
        img = np.ascontiguousarray(images[k][win])
        # cv2.LUT with a float32 table gives float32 output: the same values as the indexing lut[img]
        out[..., _SLICES[k]] = cv2.LUT(img, (_IDENTITY if lut is None else lut).reshape(256, 1, 3))
    m1, m2, mf = m_d1[win], m_d2[win], m_flow[win]
    out[..., 12] = np.where(m1, d1[win], 0)
    out[..., 13] = np.where(m2, d2[win], 0)
    out[..., 14:16] = np.where(mf[..., None], flow[win], 0)
    out[..., 16], out[..., 17], out[..., 18] = m1, m2, mf
    return np.ascontiguousarray(zoom(out, cfg, rng))
