"""Ground truth of a pair t → t+1 from the geometry, on the L1 grid (docs/design.md, Conventions).

Every L1 pixel that sees a surface is back-projected with its exact depth, carried by its object's
rigid motion and the ego-motion into the t+1 left camera, and projected: F1 = p₂ − p, D1 = fx·B/Z₁,
D2 = fx·B/Z₂ (the t+1 disparity of the same 3D point, KITTI's disp_1). KITTI's masks:
occ = every measured pixel (identical for D1, D2, F1); noc = occ where the correspondence lies inside
the other image and is not occluded there: R1 at (x − D1, y) for D1; L2 at (x + u, y + v) for F1; and for
D2 both that and R2 at (x + u − D2, y + v). "Occluded" = at the nearest pixel of the other view the
z-buffer holds a different face closer than this point's own plane.

Speed: for a face f of object j with plane w = π_f·d (d = (X, Y, 1)), the moved point times w is
(R_j + T_j π_fᵀ)·d, affine in the ray coordinates. So x₂, y₂ and D2 are ratios of three per-face affine
functions, gathered with single-channel LUTs (no per-object passes, no division by depth).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np

from distill.synth.renderer import SKY, View, affine
from distill.synth.rig import Rig
from distill.synth.scene import Scene

MAX_FLOW = 400.0  # px; the PNG codec holds ±512
MAX_DISP = 250.0  # px; the PNG codec holds < 256
OCC_TOL = 2e-3  # relative inverse-depth margin of the occlusion test


@dataclass
class PairGT:
    """Dense GT of one pair. d1, d2 H×W float32 px; flow H×W×2 float32 px (u right, v down);
    occ (measured) and noc_d1, noc_d2, noc_flow H×W bool; obj_map H×W uint8 (0 = background,
    j = moving object j); depth H×W float32 m at t (inf = sky)."""

    d1: np.ndarray
    d2: np.ndarray
    flow: np.ndarray
    occ: np.ndarray
    noc_d1: np.ndarray
    noc_d2: np.ndarray
    noc_flow: np.ndarray
    obj_map: np.ndarray
    depth: np.ndarray


def _rigid(scene: Scene, obj: int, t: int, rig: Rig) -> tuple[np.ndarray, np.ndarray]:
    """(R, T) mapping left-camera coordinates at t to left-camera coordinates at t+1 for object ``obj``."""
    r1, c1 = scene.ego.pose(t, 0, rig.baseline)
    r2, c2 = scene.ego.pose(t + 1, 0, rig.baseline)
    ro1, to1 = scene.object_pose(obj, t)
    ro2, to2 = scene.object_pose(obj, t + 1)
    # P_w = r1ᵀ P + c1;  P_l = ro1ᵀ (P_w − to1);  P_w' = ro2 P_l + to2;  P' = r2 (P_w' − c2)
    rot = r2 @ ro2 @ ro1.T @ r1.T
    tr = r2 @ (ro2 @ (ro1.T @ (c1 - to1)) + to2 - c2)
    return rot, tr


@lru_cache(maxsize=8)
def _grid(width: int, height: int) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates x, y as H×W float32 maps (read-only, shared)."""
    xs, ys = np.meshgrid(np.arange(width, dtype=np.float32), np.arange(height, dtype=np.float32))
    xs.flags.writeable = ys.flags.writeable = False
    return xs, ys


def _occluded(view: View, faces: np.ndarray, xt: np.ndarray, yt: np.ndarray, rig: Rig) -> tuple[np.ndarray, ...]:
    """(inside, occluded) H×W bool for the points of ``faces`` (H×W uint8) seen at (xt, yt) in ``view``.

    At the nearest pixel, the same face means visible; only where another face is there (a few % of
    the pixels) is this face's own plane evaluated and compared with the z-buffer.
    """
    W, H = rig.width, rig.height
    inside = (xt >= 0) & (xt <= W - 1) & (yt >= 0) & (yt <= H - 1)
    seen = cv2.remap(view.face, xt, yt, cv2.INTER_NEAREST, borderMode=cv2.BORDER_REPLICATE)
    hidden = np.zeros(H * W, bool)
    idx = np.flatnonzero(inside & (seen != faces) & (faces != SKY))  # flat indices: ~2× faster than 2D
    if len(idx):
        xi = np.clip(np.rint(xt.ravel()[idx]), 0, W - 1).astype(np.intp)
        yi = np.clip(np.rint(yt.ravel()[idx]), 0, H - 1).astype(np.intp)
        big_x, big_y = rig.rays()
        f = faces.ravel()[idx]
        own = view.plane[f, 0] * big_x[xi] + view.plane[f, 1] * big_y[yi] + view.plane[f, 2]
        at = yi * W + xi
        hidden[idx] = (view.face.ravel()[at] != f) & (view.w.ravel()[at] > own * (1 + OCC_TOL))
    hidden = hidden.reshape(H, W)
    return inside, hidden


def motion_coef(scene: Scene, face_obj: np.ndarray, rig: Rig, t: int, plane: np.ndarray) -> np.ndarray:
    """(Nf, 3, 3) per-face M_f = R_j + T_j π_fᵀ: M_f·(X, Y, 1) = (moved point at t+1) × w for the L1 pixels
    of face f (object j, plane π_f in the L1 camera, w = π_f·(X, Y, 1))."""
    motions = [_rigid(scene, j, t, rig) for j in range(len(scene.motions) + 1)]
    rot = np.stack([m[0] for m in motions])[face_obj]
    tr = np.stack([m[1] for m in motions])[face_obj]
    pl = np.where(np.isfinite(plane), plane, 0.0)
    return rot + tr[:, :, None] * pl[:, None, :]


def pair_gt(scene: Scene, face_obj: np.ndarray, rig: Rig, t: int, l1: View, r1: View, l2: View, r2: View) -> PairGT:
    """Dense GT of the pair t → t+1 from the four rendered views (their z-buffers and planes)."""
    xs, ys = _grid(rig.width, rig.height)
    faces, w = l1.face, l1.w
    surface = faces != SKY
    m = motion_coef(scene, face_obj, rig, t, l1.plane)
    nx, ny = affine(faces, m[:, 0], rig), affine(faces, m[:, 1], rig)
    dz = affine(faces, m[:, 2], rig, sky=(0.0, 0.0, 1.0))  # = Z₂·w
    ok2 = surface & (dz > np.float32(0.5) * w)  # Z₂ > 0.5 m
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.float32(1.0) / np.where(ok2, dz, np.float32(1.0))
        z1 = np.where(surface, np.float32(1.0) / np.where(surface, w, np.float32(1.0)), np.float32(np.inf))
    x2 = np.where(ok2, np.float32(rig.fx) * nx * inv + np.float32(rig.cx), np.float32(-1.0))
    y2 = np.where(ok2, np.float32(rig.fy) * ny * inv + np.float32(rig.cy), np.float32(-1.0))
    fb = np.float32(rig.fx * rig.baseline)
    d2 = np.where(ok2, fb * w * inv, np.float32(0.0))
    u = np.where(ok2, x2 - xs, np.float32(0.0))
    v = np.where(ok2, y2 - ys, np.float32(0.0))
    d1 = fb * w  # sky: w = 0
    occ = ok2 & (np.abs(u) < MAX_FLOW) & (np.abs(v) < MAX_FLOW) & (d1 < MAX_DISP) & (d2 < MAX_DISP)
    inside, hidden = _occluded(r1, faces, xs - d1, ys, rig)
    noc_d1 = occ & inside & ~hidden
    inside, hidden = _occluded(l2, faces, x2, y2, rig)
    noc_flow = occ & inside & ~hidden
    inside, hidden = _occluded(r2, faces, x2 - d2, y2, rig)
    noc_d2 = noc_flow & inside & ~hidden
    tab = np.zeros(256, np.uint8)
    tab[: len(face_obj)] = face_obj
    obj_map = cv2.LUT(faces, tab)  # sky → 0
    return PairGT(d1, d2, cv2.merge([u, v]), occ, noc_d1, noc_d2, noc_flow, obj_map, z1)
