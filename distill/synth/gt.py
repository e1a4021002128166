"""Ground truth of a pair t → t+1 from the geometry, on the L1 grid (DESIGN.md conventions).

Every L1 pixel that sees a surface is back-projected with its exact depth, carried by its object's
rigid motion and the ego-motion into the t+1 left camera, and projected: F1 = p₂ − p, D1 = fx·B/Z₁,
D2 = fx·B/Z₂ (the t+1 disparity of the same 3D point, KITTI's disp_1). KITTI's masks:
occ = every measured pixel (identical for D1, D2, F1); noc = occ where the correspondence lies inside
the other image and is not occluded there: R1 at (x − D1, y) for D1; L2 at (x + u, y + v) for F1; and for
D2 both that and R2 at (x + u − D2, y + v). "Occluded" = at the nearest pixel of the other view the
z-buffer holds a different face closer than this point's own plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from distill.synth.renderer import SKY, View, lut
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


def _occluded(view: View, faces: np.ndarray, xt: np.ndarray, yt: np.ndarray, rig: Rig) -> tuple[np.ndarray, ...]:
    """(inside, occluded) H×W bool for the points of ``faces`` (H×W uint8) seen at (xt, yt) in ``view``.

    At the nearest pixel, the same face means visible; only where another face is there (a few % of
    the pixels) is this face's own plane evaluated and compared with the z-buffer.
    """
    W, H = rig.width, rig.height
    inside = (xt >= 0) & (xt <= W - 1) & (yt >= 0) & (yt <= H - 1)
    buf = cv2.remap(cv2.merge([view.w, view.face.astype(np.float32)]), xt, yt, cv2.INTER_NEAREST,
                    borderMode=cv2.BORDER_REPLICATE)
    hidden = np.zeros((H, W), bool)
    ys, xs = np.nonzero(inside & (buf[..., 1] != faces) & (faces != SKY))
    if len(ys):
        xi = np.clip(np.rint(xt[ys, xs]), 0, W - 1).astype(np.intp)
        yi = np.clip(np.rint(yt[ys, xs]), 0, H - 1).astype(np.intp)
        big_x, big_y = rig.rays()
        f = faces[ys, xs]
        own = view.plane[f, 0] * big_x[xi] + view.plane[f, 1] * big_y[yi] + view.plane[f, 2]
        hidden[ys, xs] = (view.face[yi, xi] != f) & (view.w[yi, xi] > own * (1 + OCC_TOL))
    return inside, hidden


def pair_gt(scene: Scene, face_obj: np.ndarray, rig: Rig, t: int, l1: View, r1: View, l2: View, r2: View) -> PairGT:
    """Dense GT of the pair t → t+1 from the four rendered views (their z-buffers and planes)."""
    W, H = rig.width, rig.height
    big_x, big_y = rig.rays()
    surface = l1.face != SKY
    obj = lut(l1.face, face_obj.astype(np.float32)[:, None]).astype(np.int32)  # sky → 0
    with np.errstate(divide="ignore"):
        z1 = np.where(surface, 1.0 / np.where(surface, l1.w, 1.0), np.inf).astype(np.float32)
    zz = np.where(surface, z1, 0.0).astype(np.float32)
    p2 = np.empty((3, H, W), np.float32)
    rot, tr = _rigid(scene, 0, t, rig)
    for i in range(3):
        p2[i] = (rot[i, 0] * big_x[None, :] + rot[i, 1] * big_y[:, None] + rot[i, 2]) * zz + tr[i]
    for j in range(1, len(scene.motions) + 1):
        ys, xs = np.nonzero(obj == j)
        if len(ys) == 0:
            continue
        rot, tr = _rigid(scene, j, t, rig)
        pts = np.stack([big_x[xs], big_y[ys], np.ones(len(xs), np.float32)]) * zz[ys, xs]
        p2[:, ys, xs] = (rot @ pts + tr[:, None]).astype(np.float32)
    z2 = p2[2]
    ok2 = surface & (z2 > 0.5)
    iz2 = np.float32(1.0) / np.where(ok2, z2, np.float32(1.0))
    x2 = np.where(ok2, rig.fx * p2[0] * iz2 + rig.cx, -1.0).astype(np.float32)
    y2 = np.where(ok2, rig.fy * p2[1] * iz2 + rig.cy, -1.0).astype(np.float32)
    d2 = np.where(ok2, rig.fx * rig.baseline * iz2, 0.0).astype(np.float32)
    xs = np.arange(W, dtype=np.float32)[None, :]
    ys = np.arange(H, dtype=np.float32)[:, None]
    flow = np.stack([np.where(ok2, x2 - xs, 0.0), np.where(ok2, y2 - ys, 0.0)], axis=-1).astype(np.float32)
    d1 = np.where(surface, rig.fx * rig.baseline * l1.w, 0.0).astype(np.float32)
    occ = ok2 & (np.abs(flow).max(axis=-1) < MAX_FLOW) & (d1 < MAX_DISP) & (d2 < MAX_DISP)
    faces = l1.face
    inside, hidden = _occluded(r1, faces, xs - d1, np.repeat(ys, W, axis=1), rig)
    noc_d1 = occ & inside & ~hidden
    inside, hidden = _occluded(l2, faces, x2, y2, rig)
    noc_flow = occ & inside & ~hidden
    inside, hidden = _occluded(r2, faces, x2 - d2, y2, rig)
    noc_d2 = noc_flow & inside & ~hidden
    obj_map = obj.astype(np.uint8)
    return PairGT(d1, d2, flow, occ, noc_d1, noc_d2, noc_flow, obj_map, z1)
