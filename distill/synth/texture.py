"""Surface appearance: one texture tile per face, packed into a single float32 atlas.

A tile is a procedural function of the face's own metric coordinates (u along e1, v along e2), so a
3D point looks the same from every camera and at every frame; the renderer samples it with one
bilinear ``cv2.remap`` per view. Texture at several scales (octaves of smooth noise from 3 to 64
texels), painted structure (lane markings, window grids), and textureless faces (amp ≈ 0.01): the
cases where real stereo and flow fail. Tiles are band-limited (Gaussian σ = 0.7 texel) so that
bilinear resampling in other views stays at the noise floor.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

MARGIN = 3  # texels of reflected border around each tile (edge pixels sample slightly outside a face)
ATLAS_WIDTH = 4096
MAX_TILE = 4000  # px; cv2.remap needs coordinates < 32767
OCTAVES = ((3.0, 0.35), (8.0, 0.3), (24.0, 0.2), (64.0, 0.15))  # (cell size in texels, weight)
LUM_SCALE = 16000.0  # the atlas stores luminance × LUM_SCALE as uint16 (≤ 4.0 → 64000): half float32's memory
# traffic in the per-view remap (1.4 vs 3.0 ms at full size), quantisation 6e-5


@dataclass(frozen=True)
class Atlas:
    """image (Ha, Wa) uint16 luminance factor × LUM_SCALE (mean factor ≈ 1); per face: x0, y0 (atlas px
    of texel (0, 0)'s centre), texel (m per texel)."""

    image: np.ndarray
    x0: np.ndarray
    y0: np.ndarray
    texel: np.ndarray


def _noise(rng: np.random.Generator, nv: int, nu: int, amp: float) -> np.ndarray:
    """1 + amp × (zero-mean, unit-ish std multi-octave smooth noise), (nv, nu) float32.

    Summed like a Laplacian pyramid: each octave's random grid is added to the coarser octaves'
    sum upsampled to its own grid, so only the finest grid is resized to full size (one cubic
    resize instead of four; 2–3× faster than summing octaves at full size).
    """
    grids = []
    for cell, weight in OCTAVES:  # drawn fine to coarse
        gh, gw = max(2, int(np.ceil(nv / cell)) + 1), max(2, int(np.ceil(nu / cell)) + 1)
        grids.append(rng.standard_normal((gh, gw)).astype(np.float32) * np.float32(2.0 * amp * weight))
    acc = grids[-1]
    for grid in grids[-2::-1]:  # coarse to fine
        acc = grid + cv2.resize(acc, (grid.shape[1], grid.shape[0]), interpolation=cv2.INTER_CUBIC)
    return cv2.resize(acc + np.float32(1.0), (nu, nv), interpolation=cv2.INTER_CUBIC)


def _tile(tex: dict, extent: tuple[float, float], texel: float) -> np.ndarray:
    """The tile of one face: (nv, nu) uint16 (luminance × LUM_SCALE), from its texture description and size in m."""
    nu = int(np.ceil(extent[0] / texel)) + 1
    nv = int(np.ceil(extent[1] / texel)) + 1
    a, sgn = tex.get("face", (0, 0))
    rng = np.random.default_rng([int(tex.get("seed", 0)), a, sgn + 1])
    img = _noise(rng, nv, nu, float(tex.get("amp", 0.2)))
    u = (np.arange(nu, dtype=np.float32) + 0.5) * texel  # metres along e1
    v = (np.arange(nv, dtype=np.float32) + 0.5) * texel  # metres along e2
    kind = tex["kind"]
    if kind == "road":  # e1 across the road, e2 along it: kerb lines and a dashed centre line
        lane = tex["lane"]
        width = extent[0]
        line = (np.abs(u - 0.25) < 0.07) | (np.abs(u - (width - 0.25)) < 0.07)
        centre = (np.abs(u - lane) < 0.07)[None, :] & ((v % 9.0) < 3.0)[:, None]
        img = np.where(line[None, :] | centre, np.float32(2.6) + 0.1 * (img - 1), img)
    elif kind == "facade":  # window grid: dark glass rectangles, one row per floor
        fl, win = tex["floor"], tex["window"]
        axis = tex.get("face", (0, 1))[0]
        along, up = (v, u) if axis == 0 else (u, v)  # x-faces: e1 = y (height), e2 = z; z-faces: e1 = x, e2 = y
        col = (along % (win * 1.8)) < win
        row = ((up % fl) > 0.35 * fl) & ((up % fl) < 0.85 * fl)
        glass = (col[:, None] & row[None, :]) if axis == 0 else (row[:, None] & col[None, :])
        img = np.where(glass, np.float32(0.35) + 0.5 * (img - 1), img)
    img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), 0.7)
    return cv2.multiply(cv2.max(img, 0.05), LUM_SCALE, dtype=cv2.CV_16U)  # ≤ 4.096: saturates at 65535


def build_atlas(textures: list[dict], e1: np.ndarray, e2: np.ndarray, coarsen: float = 1.0) -> Atlas:
    """Pack the tiles of all faces (texture descriptions, edge vectors (Nf, 3) in m) into one atlas.

    ``coarsen`` multiplies every texel size (images smaller than KITTI's need proportionally fewer texels).
    """
    ext = np.stack([np.linalg.norm(e1, axis=1), np.linalg.norm(e2, axis=1)], axis=1)
    texel = np.array([t["texel"] for t in textures], dtype=np.float64) * max(coarsen, 1.0)
    texel = np.maximum(texel, ext.max(axis=1) / (MAX_TILE - 2 * MARGIN - 2))
    tiles = [_tile(t, (ext[i, 0], ext[i, 1]), texel[i]) for i, t in enumerate(textures)]
    tiles = [cv2.copyMakeBorder(t, MARGIN, MARGIN, MARGIN, MARGIN, cv2.BORDER_REFLECT) for t in tiles]
    width = max(ATLAS_WIDTH, max(t.shape[1] for t in tiles))
    order = sorted(range(len(tiles)), key=lambda i: -tiles[i].shape[0])
    pos: dict[int, tuple[int, int]] = {}
    x = y = shelf = 0
    for i in order:  # shelf packing, tallest first
        h, w = tiles[i].shape
        if x + w > width:
            x, y, shelf = 0, y + shelf, 0
        pos[i] = (x, y)
        x, shelf = x + w, max(shelf, h)
    atlas = np.full((y + shelf, width), LUM_SCALE, np.uint16)
    for i, (px, py) in pos.items():
        h, w = tiles[i].shape
        atlas[py : py + h, px : px + w] = tiles[i]
    # texel (0, 0) centre sits at (px + MARGIN, py + MARGIN): tx = x0 + u/texel − 0.5
    x0 = np.array([pos[i][0] + MARGIN for i in range(len(tiles))], dtype=np.float64)
    y0 = np.array([pos[i][1] + MARGIN for i in range(len(tiles))], dtype=np.float64)
    return Atlas(atlas, x0, y0, texel)
