"""Training augmentation exactly as the official code's filter chain (docs/training.md).

Order: REFLECT-pad every tensor (GT included) to ``pad_to`` → one shared random crop → colour
(probability p, each image its own gamma, multiplicative brightness, per-channel factors, clip) →
zoom (probability 0.5, one s ~ U[1, 1.8] for all tensors: AREA resize, disparities × width ratio,
flow × (w, h) ratios, centre crop back). All randomness comes from the ``rng`` passed in, so a
sample is a pure function of (seed, epoch, position).

The reference chain (``stack`` → ``augment``) works on H×W×C float32 numpy: images in [0, 1]; labels in
positive px; masks 0/1 float that become fractional under AREA zoom (still valid where > 0, as the official
masks test ``!= 0``). Training uses :func:`augment_sample`: the same draws on the kept window only, uint8
images, C×H×W outputs (its differences to the reference are bounded and tested: tests/training/test_augment.py).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import cv2
import numpy as np

from distill.labels.shard import IMAGE_KEYS


@dataclass(frozen=True)
class Augment:
    """The official augmentation's parameters (docs/training.md, Loss, augmentation); sizes are (W, H) in px."""

    pad_to: tuple[int, int] = (1280, 384)
    crop: tuple[int, int] = (896, 320)
    color_p: float = 0.5
    zoom_p: float = 0.5
    gamma: tuple[float, float] = (0.8, 1.2)
    brightness: tuple[float, float] = (0.5, 2.0)
    channel: tuple[float, float] = (0.8, 1.2)
    zoom: tuple[float, float] = (1.0, 1.8)


# channel layout of the stacked tensor: 4 images, d1, d2, flow u v, masks d1 d2 flow
_SLICES = {"l1": slice(0, 3), "r1": slice(3, 6), "l2": slice(6, 9), "r2": slice(9, 12), "d1": slice(12, 13),
           "d2": slice(13, 14), "flow": slice(14, 16), "m_d1": slice(16, 17), "m_d2": slice(17, 18),
           "m_flow": slice(18, 19)}


def stack(images: dict[str, np.ndarray], d1, d2, flow, m_d1, m_d2, m_flow) -> np.ndarray:
    """One H×W×19 float32 array (uint8 images → [0, 1]; invalid label pixels set to 0 as KITTI stores them)."""
    h, w = images["l1"].shape[:2]
    out = np.empty((h, w, 19), np.float32)
    for k in IMAGE_KEYS:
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
    for k in IMAGE_KEYS:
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


def _take(a: np.ndarray, y: int, h: int, x: int, w: int) -> np.ndarray:
    """Rows y … y+h−1, columns x … x+w−1 of ``a`` as if reflect-padded (numpy 'reflect'), any H×W[×C] dtype.

    Inside the image: a strided view (cv2 reads views without a copy). Over the edge: the inside part plus
    cv2.copyMakeBorder's REFLECT_101, which is numpy's 'reflect' (edge pixel not repeated) and ~10x faster
    than gathering through index arrays. Borders as wide as the image fall back to the index gather.
    """
    hh, ww = a.shape[:2]
    top, left = max(0, -y), max(0, -x)
    bottom, right = max(0, y + h - hh), max(0, x + w - ww)
    if not (top or bottom or left or right):
        return a[y:y + h, x:x + w]
    if max(top, bottom) >= hh or max(left, right) >= ww or a.ndim > 3 or (a.ndim == 3 and a.shape[2] > 4):
        return a[np.ix_(_reflect_index(np.arange(y, y + h), hh), _reflect_index(np.arange(x, x + w), ww))]
    view = a[y + top:y + h - bottom, x + left:x + w - right]
    if a.dtype == np.bool_:
        return cv2.copyMakeBorder(view.view(np.uint8), top, bottom, left, right, cv2.BORDER_REFLECT_101).view(bool)
    out = cv2.copyMakeBorder(view, top, bottom, left, right, cv2.BORDER_REFLECT_101)
    return out if out.ndim == a.ndim else out[..., None]


def _color_luts(cfg: Augment, rng: np.random.Generator) -> list[np.ndarray | None]:
    """Per image a 256×1×3 uint8 table: :func:`color`'s float32 result for every uint8 value, rounded back to
    uint8 (drawn in the reference's rng order; None when colour does not fire)."""
    if rng.random() >= cfg.color_p:
        return [None] * len(IMAGE_KEYS)
    base = np.arange(256, dtype=np.float32) * np.float32(1 / 255)
    luts: list[np.ndarray | None] = []
    for _ in IMAGE_KEYS:
        gamma = rng.uniform(*cfg.gamma)
        bright = rng.uniform(*cfg.brightness)
        chan = rng.uniform(*cfg.channel, size=3).astype(np.float32)
        lut = np.clip(np.power(base, np.float32(gamma))[:, None] * np.float32(bright) * chan, 0.0, 1.0)
        luts.append(np.rint(lut * 255).astype(np.uint8).reshape(256, 1, 3))
    return luts


def zoom_window(crop: tuple[int, int], s: float | None) -> tuple[int, int, int, int] | None:
    """(y, x, h, w) of the part of a (W, H) crop that a zoom by ``s`` + centre crop keeps; None = no zoom.

    The reference resizes the crop to (int(s·H), int(s·W)) and cuts the centre back out; here the kept
    source window (H·H/int(s·H) × W·W/int(s·W), rounded to whole pixels, centred) is resized straight to
    the crop: the same scale up to < 1 px over the window, the output-size work instead of up to 3.2× it.
    """
    if s is None:
        return None
    cw, ch = crop
    nh, nw = int(s * ch), int(s * cw)
    if (nh, nw) == (ch, cw):
        return None
    wh, ww = max(1, round(ch * ch / nh)), max(1, round(cw * cw / nw))
    if (wh, ww) == (ch, cw):
        return None
    return (ch - wh) // 2, (cw - ww) // 2, wh, ww


def augment_sample(images: dict[str, np.ndarray], d1, d2, flow, m_d1, m_d2, m_flow, cfg: Augment,
                   rng: np.random.Generator, out: Mapping[str, np.ndarray] | None = None,
                   conf: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """The chain of :func:`augment` (same rng draws, same parameters), computed on the kept window only.

    In: H×W×3 uint8 images, H×W float32 d1/d2 (px), H×W×2 flow (px), H×W bool masks. Out (C×h×w, (w, h) =
    cfg.crop): l1, r1, l2, r2 3×h×w **uint8**; d1, d2 1×h×w and flow 2×h×w float32 px; valid_d1, valid_d2,
    valid_flow 1×h×w bool. Why it is fast: every random parameter is drawn first (crop, colour, zoom, in the
    reference's order), so the one source window that survives crop + zoom is known up front; it is gathered
    straight from the unpadded arrays through reflect indices, the colour chain is one uint8 LUT per image
    (cv2.LUT), the zoom is one AREA resize of that window to the crop, and the images stay uint8 (4× less to
    ship from a DataLoader worker; :func:`distill.training.data.images_to_float` gives [0, 1] float32 in the main
    process). Differences to :func:`augment` (tested): images are rounded to uint8 after colour and after
    zoom (≤ 1/255), and the zoom window is whole pixels (scale off by < 1 px over the crop; disparities and
    flow are multiplied by the window's actual ratios, so labels and images stay consistent). Masks are
    valid where the AREA-zoomed mask is > 0, as the official code. ``out`` (the same keys and shapes, e.g. one
    sample's slot of a batch) is written in place instead of allocating (:meth:`TrainDataset.__getitems__`).
    ``conf`` (H×W float32 confidences of d1, d2, flow in [0, 1], 0 where invalid) adds conf_d1, conf_d2, conf_flow
    1×h×w float32: the same window, AREA-zoomed as the masks. Drawing no random number, it leaves the rest as is.
    """
    h, w = images["l1"].shape[:2]
    ph, pw = max(cfg.pad_to[1] - h, 0), max(cfg.pad_to[0] - w, 0)
    hp, wp = h + ph, w + pw
    cw, ch = cfg.crop
    if hp < ch or wp < cw:
        raise ValueError(f"cannot crop {cw}x{ch} from {wp}x{hp}; pad_to must be at least the crop")
    y0 = int(rng.integers(0, hp - ch + 1))
    x0 = int(rng.integers(0, wp - cw + 1))
    luts = _color_luts(cfg, rng)
    s = rng.uniform(*cfg.zoom) if rng.random() < cfg.zoom_p else None
    zw = zoom_window(cfg.crop, s)
    wy, wx, wh, ww = zw if zw is not None else (0, 0, ch, cw)
    win = (y0 + wy - ph // 2, wh, x0 + wx - pw // 2, ww)  # the kept window in unpadded coordinates
    dst = dict(out) if out is not None else empty_sample(cfg.crop, conf is not None)
    for k, lut in zip(IMAGE_KEYS, luts, strict=True):
        img = _take(images[k], *win)
        if lut is not None:
            img = cv2.LUT(img, lut)
        if zw is not None:
            img = cv2.resize(img, (cw, ch), interpolation=cv2.INTER_AREA)
        _split_into(img, dst[k])
    masks = [_take(m, *win) for m in (m_d1, m_d2, m_flow)]
    u, v = cv2.split(_take(flow, *win))
    planes = ((_take(d1, *win), masks[0]), (_take(d2, *win), masks[1]), (u, masks[2]), (v, masks[2]))
    lab = [dst["d1"][0], dst["d2"][0], dst["flow"][0], dst["flow"][1]]  # h×w planes, written in place
    buf = lab if zw is None else list(np.empty((4, wh, ww), np.float32))
    for i, (p, m) in enumerate(planes):  # invalid pixels → 0, as KITTI stores them (and the reference stacks them)
        buf[i][...] = 0
        cv2.copyTo(p, np.asarray(m, bool).view(np.uint8), buf[i])  # in place; ~10x np.copyto(where=)
    if zw is None:
        valid = masks
    else:
        for i in range(4):
            cv2.resize(buf[i], (cw, ch), dst=lab[i], interpolation=cv2.INTER_AREA)
        # AREA-zoomed masks are fractional; the official code counts every non-zero pixel as valid
        zm = cv2.resize(np.dstack(masks).astype(np.float32), (cw, ch), interpolation=cv2.INTER_AREA) > 0
        valid = [zm[..., 0], zm[..., 1], zm[..., 2]]
        for i in range(3):
            lab[i] *= np.float32(cw / ww)
        lab[3] *= np.float32(ch / wh)
    for c, m in zip(("d1", "d2", "flow"), valid, strict=True):
        dst[f"valid_{c}"][0] = m
    if conf is not None:
        for c, p in zip(("d1", "d2", "flow"), conf, strict=True):
            win_p = np.ascontiguousarray(_take(np.asarray(p, np.float32), *win))
            dst[f"conf_{c}"][0] = win_p if zw is None else cv2.resize(win_p, (cw, ch), interpolation=cv2.INTER_AREA)
    return dst


def _split_into(img: np.ndarray, out: np.ndarray) -> None:
    """H×W×3 → the 3×H×W ``out``: cv2.split writes the planes in place, ~3x faster than a transposed copy."""
    planes = list(out)
    got = cv2.split(img, planes)
    for p, g in zip(planes, got, strict=True):
        if g.ctypes.data != p.ctypes.data:  # cv2 allocated instead (e.g. a non-contiguous plane): copy
            np.copyto(p, g)


def empty_sample(crop: tuple[int, int], confidence: bool = False) -> dict[str, np.ndarray]:
    """Uninitialised outputs of :func:`augment_sample` for a (W, H) crop (C×H×W each); ``confidence``: with
    conf_d1, conf_d2, conf_flow."""
    cw, ch = crop
    out = {k: np.empty((3, ch, cw), np.uint8) for k in IMAGE_KEYS}
    out.update(d1=np.empty((1, ch, cw), np.float32), d2=np.empty((1, ch, cw), np.float32),
               flow=np.empty((2, ch, cw), np.float32))
    out.update({f"valid_{c}": np.empty((1, ch, cw), np.bool_) for c in ("d1", "d2", "flow")})
    if confidence:
        out.update({f"conf_{c}": np.empty((1, ch, cw), np.float32) for c in ("d1", "d2", "flow")})
    return out
