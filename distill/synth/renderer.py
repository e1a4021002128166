"""Render one camera view of a Scene: a z-buffer of planar faces, then one atlas lookup per pixel.

Per face (vectorised over faces): transform to the camera, cull back faces, clip the rectangle at the
near plane, project, rasterise it in its bounding box (cv2.fillConvexPoly), and z-test the exact
inverse depth of its plane, w = 1/Z, which is affine in the normalised ray coordinates (X, Y):
w = (n·d)/k for the plane n·P = k and the ray d = (X, Y, 1). Texture coordinates times w are affine
too (perspective-correct mapping), so after the z-buffer one gather of per-face coefficients and one
``cv2.remap`` give every pixel's surface appearance. Pixels where no face is hit are sky (w = 0).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from distill.synth.rig import Rig
from distill.synth.scene import Scene
from distill.synth.texture import Atlas

Z_NEAR = 0.2  # m
SHIFT = 4  # fillConvexPoly sub-pixel bits
SKY = 255  # face index of "no surface": faces are uint8 so that per-face tables are one cv2.LUT away



@dataclass
class View:
    """One rendered view. image H×W×3 uint8 RGB; w H×W float32 inverse depth 1/Z in 1/m (0 = sky);
    face H×W uint8 face index (SKY = 255; a scene has < 255 faces); plane (Nf, 3) float64:
    w = plane·(X, Y, 1) for every face's plane in this camera (back faces included: visibility tests)."""

    image: np.ndarray
    w: np.ndarray
    face: np.ndarray
    plane: np.ndarray


@dataclass(frozen=True)
class FaceSet:
    """The scene's faces as arrays, their atlas placement and the scene's lighting."""

    obj: np.ndarray
    origin: np.ndarray
    e1: np.ndarray
    e2: np.ndarray
    normal: np.ndarray
    albedo: np.ndarray
    sun: np.ndarray
    atlas: Atlas

    @classmethod
    def from_scene(cls, scene: Scene, atlas: Atlas, sun: np.ndarray) -> FaceSet:
        a = scene.arrays()
        return cls(a["obj"], a["origin"], a["e1"], a["e2"], a["normal"], a["albedo"], sun, atlas)


def camera_faces(scene: Scene, faces: FaceSet, r_cw: np.ndarray, centre: np.ndarray, t: int):
    """Faces in camera coordinates: origin, e1, e2, normal (Nf, 3) and world normals (Nf, 3)."""
    n_obj = len(scene.motions) + 1
    rot = np.empty((n_obj, 3, 3))
    tr = np.empty((n_obj, 3))
    rot_w = np.empty((n_obj, 3, 3))
    for j in range(n_obj):
        r_o, t_o = scene.object_pose(j, t)
        rot[j], tr[j], rot_w[j] = r_cw @ r_o, r_cw @ (t_o - centre), r_o
    r = rot[faces.obj]
    o = np.einsum("fij,fj->fi", r, faces.origin) + tr[faces.obj]
    e1 = np.einsum("fij,fj->fi", r, faces.e1)
    e2 = np.einsum("fij,fj->fi", r, faces.e2)
    n = np.einsum("fij,fj->fi", r, faces.normal)
    n_world = np.einsum("fij,fj->fi", rot_w[faces.obj], faces.normal)
    return o, e1, e2, n, n_world


def _clip_near(poly: np.ndarray) -> np.ndarray:
    """Sutherland–Hodgman clip of a 3D polygon (k, 3) against z ≥ Z_NEAR."""
    out = []
    k = len(poly)
    for i in range(k):
        a, b = poly[i], poly[(i + 1) % k]
        ina, inb = a[2] >= Z_NEAR, b[2] >= Z_NEAR
        if ina:
            out.append(a)
        if ina != inb:
            s = (Z_NEAR - a[2]) / (b[2] - a[2])
            out.append(a + s * (b - a))
    return np.array(out)


def _clip_rect(pts: np.ndarray, x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Sutherland–Hodgman clip of a 2D polygon (k, 2) to a rectangle (keeps fillConvexPoly in range)."""
    for axis, bound, keep_ge in ((0, x0, True), (0, x1, False), (1, y0, True), (1, y1, False)):
        if len(pts) == 0:
            break
        out = []
        for i in range(len(pts)):
            a, b = pts[i], pts[(i + 1) % len(pts)]
            ina = a[axis] >= bound if keep_ge else a[axis] <= bound
            inb = b[axis] >= bound if keep_ge else b[axis] <= bound
            if ina:
                out.append(a)
            if ina != inb:
                s = (bound - a[axis]) / (b[axis] - a[axis])
                out.append(a + s * (b - a))
        pts = np.array(out)
    return pts


def render_view(scene: Scene, faces: FaceSet, rig: Rig, t: int, view: int, gain: float,
                rng: np.random.Generator | None, noise_sigma: float) -> View:
    """Render camera ``view`` (0 left, 1 right) at frame t. ``gain`` scales the exposure; noise is
    Gaussian with std ``noise_sigma`` DN drawn from ``rng``."""
    r_cw, centre = scene.ego.pose(t, view, rig.baseline)
    o, e1, e2, n, n_world = camera_faces(scene, faces, r_cw, centre, t)
    big_x, big_y = rig.rays()
    W, H, nf = rig.width, rig.height, len(o)
    k = np.einsum("fi,fi->f", n, o)  # plane n·P = k; k < 0 ⇔ the face looks at the camera
    with np.errstate(divide="ignore"):
        plane = n / k[:, None]  # w = plane·(X, Y, 1)
    wbuf = np.zeros((H, W), np.float32)
    if nf >= SKY:
        raise ValueError(f"a scene may hold at most {SKY - 1} faces, this one has {nf}")
    fbuf = np.full((H, W), SKY, np.uint8)
    for f in np.nonzero(k < -1e-9)[0]:
        poly = _clip_near(np.stack([o[f], o[f] + e1[f], o[f] + e1[f] + e2[f], o[f] + e2[f]]))
        if len(poly) < 3:
            continue
        pts = np.stack([rig.fx * poly[:, 0] / poly[:, 2] + rig.cx, rig.fy * poly[:, 1] / poly[:, 2] + rig.cy], 1)
        pts = _clip_rect(pts, -1.0, -1.0, W, H)
        if len(pts) < 3:
            continue
        bx0, by0 = max(int(np.floor(pts[:, 0].min())), 0), max(int(np.floor(pts[:, 1].min())), 0)
        bx1, by1 = min(int(np.ceil(pts[:, 0].max())) + 1, W), min(int(np.ceil(pts[:, 1].max())) + 1, H)
        if bx1 <= bx0 or by1 <= by0:
            continue
        mask = np.zeros((by1 - by0, bx1 - bx0), np.uint8)
        fixed = np.round((pts - (bx0, by0)) * (1 << SHIFT)).astype(np.int32)
        cv2.fillConvexPoly(mask, fixed, 1, lineType=cv2.LINE_8, shift=SHIFT)
        p = plane[f].astype(np.float32)
        wb = p[0] * big_x[None, bx0:bx1] + p[1] * big_y[by0:by1, None] + p[2]
        sub_w = wbuf[by0:by1, bx0:bx1]
        upd = (wb > sub_w) & mask.view(bool)
        np.copyto(sub_w, wb, where=upd)
        np.copyto(fbuf[by0:by1, bx0:bx1], np.uint8(f), where=upd)
    image = _shade(faces, o, e1, e2, n_world, plane, big_x, big_y, wbuf, fbuf, gain, rig)
    if noise_sigma > 0 and rng is not None:
        noise = rng.standard_normal(image.shape, dtype=np.float32)
        image = cv2.scaleAdd(noise, float(noise_sigma), image)
    return View(cv2.add(image, 0.0, dtype=cv2.CV_8U), wbuf, fbuf, plane)  # rounds and saturates


def lut(face: np.ndarray, table: np.ndarray) -> np.ndarray:
    """Per-pixel lookup ``table[face]`` for a uint8 face image and a (≤ 256, C ≤ 4) float32 table → H×W×C."""
    tab = np.zeros((256, table.shape[1]), np.float32)
    tab[: len(table)] = table
    c = table.shape[1]
    src = face if c == 1 else cv2.merge([face] * c)
    return cv2.LUT(src, tab.reshape(256, 1, c))


def _shade(faces: FaceSet, o, e1, e2, n_world, plane, big_x, big_y, wbuf, fbuf, gain, rig) -> np.ndarray:
    """Colour of every pixel: atlas luminance × face albedo × Lambert shading × gain, or sky. H×W×3 float32."""
    nf = len(o)
    at = faces.atlas
    # tx·w = (x0 − ½)·w + (ê1·d)/s − (ê1·o)/s·w, likewise ty with e2: per-face coefficients of (X, Y, 1).
    coef = np.zeros((nf, 6))
    for j, (e, base) in enumerate(((e1, at.x0), (e2, at.y0))):
        unit = e / np.linalg.norm(e, axis=1, keepdims=True) / at.texel[:, None]
        off = base - 0.5 - np.einsum("fi,fi->f", unit, o)
        coef[:, 3 * j : 3 * j + 3] = np.where(np.isfinite(plane), off[:, None] * plane, 0.0) + unit
    sky = fbuf == SKY
    w = wbuf.copy()
    w[sky] = 1.0
    cx, cy = lut(fbuf, coef[:, :3]), lut(fbuf, coef[:, 3:])
    tx = (cx[..., 0] * big_x[None, :] + cx[..., 1] * big_y[:, None] + cx[..., 2]) / w
    ty = (cy[..., 0] * big_x[None, :] + cy[..., 1] * big_y[:, None] + cy[..., 2]) / w
    lum = cv2.remap(at.image, tx, ty, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    lambert = np.clip(n_world @ faces.sun, 0.0, None)
    colour = faces.albedo * (0.45 + 0.7 * lambert)[:, None] * (200.0 * gain)
    image = lut(fbuf, colour) * lum[..., None]
    if sky.any():
        rows = np.linspace(0.0, 1.0, rig.height, dtype=np.float32)[:, None, None]
        sky_rgb = (np.array([150.0, 185.0, 235.0], np.float32) + rows * np.array([60.0, 45.0, 15.0], np.float32))
        image[sky] = np.broadcast_to(np.minimum(sky_rgb * np.float32(gain), 255.0), image.shape)[sky]
    return image
