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
    # cv2.resize handles at most 4 channels per call for some paths; resize in groups of 4
    parts = [cv2.resize(x[..., i:i + 4], (nw, nh), interpolation=cv2.INTER_AREA) for i in range(0, x.shape[2], 4)]
    big = np.concatenate([p if p.ndim == 3 else p[..., None] for p in parts], axis=2)
    wr, hr = np.float32(nw / w), np.float32(nh / h)
    big[..., 12:14] *= wr
    big[..., 14] *= wr
    big[..., 15] *= hr
    y0, x0 = (nh - h) // 2, (nw - w) // 2
    return big[y0:y0 + h, x0:x0 + w]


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
