"""Render one camera view of a Scene: a z-buffer of planar faces, then one atlas lookup per pixel.

Per face (vectorised over faces): transform to the camera, cull back faces, clip the rectangle at the
near plane, project, rasterise it in its bounding box (cv2.fillConvexPoly), and z-test the exact
inverse depth of its plane, w = 1/Z, which is affine in the normalised ray coordinates (X, Y):
w = (n·d)/k for the plane n·P = k and the ray d = (X, Y, 1). Texture coordinates times w are affine
too (perspective-correct mapping), so after the z-buffer one gather of per-face coefficients and one
``cv2.remap`` give every pixel's surface appearance. Pixels where no face is hit are sky (w = 0).

Speed (docs/synth.md): the coplanar ground faces are drawn first without a z-test and their w is one
pass; per-face work is limited to each face's bounding box; per-pixel tables are single-channel
``cv2.LUT`` gathers (a 3-channel numpy broadcast costs ~10× a 1-channel pass); everything is float32.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from distill.synth.noise import NoisePool
from distill.synth.rig import Rig
from distill.synth.scene import Scene
from distill.synth.texture import LUM_SCALE, Atlas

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
    ground: np.ndarray  # (Nf,) bool: static faces coplanar with face 0 (road and sidewalks)

    @classmethod
    def from_scene(cls, scene: Scene, atlas: Atlas, sun: np.ndarray) -> FaceSet:
        a = scene.arrays()
        n, o = a["normal"], a["origin"]
        ground = ((a["obj"] == 0) & np.isclose(n, n[0]).all(axis=1)
                  & np.isclose(np.einsum("fi,fi->f", n, o), n[0] @ o[0]))
        return cls(a["obj"], o, a["e1"], a["e2"], n, a["albedo"], sun, atlas, ground)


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


def _screen_poly(o: np.ndarray, e1: np.ndarray, e2: np.ndarray, rig: Rig) -> np.ndarray | None:
    """The face (camera coordinates) clipped at the near plane, projected and clipped to the image: (k, 2) px."""
    poly = _clip_near(np.stack([o, o + e1, o + e1 + e2, o + e2]))
    if len(poly) < 3:
        return None
    pts = np.stack([rig.fx * poly[:, 0] / poly[:, 2] + rig.cx, rig.fy * poly[:, 1] / poly[:, 2] + rig.cy], 1)
    pts = _clip_rect(pts, -1.0, -1.0, rig.width, rig.height)
    return pts if len(pts) >= 3 else None


def screen_polys(o: np.ndarray, e1: np.ndarray, e2: np.ndarray, rig: Rig, idx: np.ndarray) -> dict[int, np.ndarray]:
    """Image polygons (k, 2) px of faces ``idx``, clipped at the near plane and to the image; faces that
    vanish are left out. Projected all at once; only faces that cross a clip boundary take the slow path."""
    corners = o[idx, None, :] + np.stack([0 * e1[idx], e1[idx], e1[idx] + e2[idx], e2[idx]], axis=1)  # (n, 4, 3)
    z = corners[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        px = np.stack([rig.fx * corners[..., 0] / z + rig.cx, rig.fy * corners[..., 1] / z + rig.cy], axis=-1)
    easy = ((z >= Z_NEAR).all(axis=1) & (px[..., 0] >= -1.0).all(axis=1) & (px[..., 0] <= rig.width).all(axis=1)
            & (px[..., 1] >= -1.0).all(axis=1) & (px[..., 1] <= rig.height).all(axis=1))
    out = {}
    for i, f in enumerate(idx):
        pts = px[i] if easy[i] else _screen_poly(o[f], e1[f], e2[f], rig)
        if pts is not None:
            out[int(f)] = pts
    return out


def _draw_ground(faces: FaceSet, o, e1, e2, plane, front, rig: Rig, wbuf, fbuf, big_x, big_y) -> None:
    """The coplanar ground faces straight into the empty buffers: they never overlap one another, so no
    z-test is needed, and w of their common plane is one pass over the rows they cover."""
    ground = np.nonzero(front & faces.ground)[0][::-1]  # reversed: at a shared edge the first face wins
    y0, y1 = rig.height, 0
    for f, pts in screen_polys(o, e1, e2, rig, ground).items():
        cv2.fillConvexPoly(fbuf, np.round(pts * (1 << SHIFT)).astype(np.int32), int(f), cv2.LINE_8, SHIFT)
        y0 = min(y0, max(int(np.floor(pts[:, 1].min())), 0))
        y1 = max(y1, min(int(np.ceil(pts[:, 1].max())) + 1, rig.height))
    if y1 > y0:
        p = plane[ground[0]].astype(np.float32)
        wg = (p[1] * big_y[y0:y1])[:, None] + (p[0] * big_x + p[2])[None, :]
        np.copyto(wbuf[y0:y1], wg, where=fbuf[y0:y1] != SKY)


def rasterise(faces: FaceSet, o, e1, e2, plane, k, rig: Rig) -> tuple[np.ndarray, np.ndarray]:
    """Z-buffer of the faces in camera coordinates: (w H×W float32, face H×W uint8)."""
    big_x, big_y = rig.rays()
    W, H = rig.width, rig.height
    wbuf = np.zeros((H, W), np.float32)
    fbuf = np.full((H, W), SKY, np.uint8)
    front = k < -1e-9  # k < 0 ⇔ the face looks at the camera
    _draw_ground(faces, o, e1, e2, plane, front, rig, wbuf, fbuf, big_x, big_y)
    mask_buf = np.empty(H * W, np.uint8)
    upd_buf = np.empty(H * W, bool)
    for f, pts in screen_polys(o, e1, e2, rig, np.nonzero(front & ~faces.ground)[0]).items():
        bx0, by0 = max(int(np.floor(pts[:, 0].min())), 0), max(int(np.floor(pts[:, 1].min())), 0)
        bx1, by1 = min(int(np.ceil(pts[:, 0].max())) + 1, W), min(int(np.ceil(pts[:, 1].max())) + 1, H)
        if bx1 <= bx0 or by1 <= by0:
            continue
        shape = (by1 - by0, bx1 - bx0)
        mask = mask_buf[: shape[0] * shape[1]].reshape(shape)
        mask[:] = 0
        fixed = np.round((pts - (bx0, by0)) * (1 << SHIFT)).astype(np.int32)
        cv2.fillConvexPoly(mask, fixed, 1, lineType=cv2.LINE_8, shift=SHIFT)
        p = plane[f].astype(np.float32)
        wb = (p[1] * big_y[by0:by1])[:, None] + (p[0] * big_x[bx0:bx1] + p[2])[None, :]
        sub_w = wbuf[by0:by1, bx0:bx1]
        upd = np.greater(wb, sub_w, out=upd_buf[: shape[0] * shape[1]].reshape(shape))
        upd &= mask.view(bool)
        np.copyto(sub_w, wb, where=upd)
        np.copyto(fbuf[by0:by1, bx0:bx1], np.uint8(f), where=upd)
    return wbuf, fbuf


def render_view(scene: Scene, faces: FaceSet, rig: Rig, t: int, view: int, gain: float,
                rng: np.random.Generator | None, noise: NoisePool | None) -> View:
    """Render camera ``view`` (0 left, 1 right) at frame t. ``gain`` scales the exposure; sensor noise is
    drawn from ``noise`` (rows picked by ``rng``; either None: noise-free)."""
    r_cw, centre = scene.ego.pose(t, view, rig.baseline)
    o, e1, e2, n, n_world = camera_faces(scene, faces, r_cw, centre, t)
    if len(o) >= SKY:
        raise ValueError(f"a scene may hold at most {SKY - 1} faces, this one has {len(o)}")
    k = np.einsum("fi,fi->f", n, o)  # plane n·P = k
    with np.errstate(divide="ignore", invalid="ignore"):
        plane = n / k[:, None]  # w = plane·(X, Y, 1)
    wbuf, fbuf = rasterise(faces, o, e1, e2, plane, k, rig)
    image = _shade(faces, o, e1, e2, n_world, plane, wbuf, fbuf, gain, rig)
    if noise is not None and rng is not None:
        return View(noise.add(image, rng), wbuf, fbuf, plane)
    return View(cv2.add(image, 0.0, dtype=cv2.CV_8U), wbuf, fbuf, plane)  # rounds and saturates


def lut1(face: np.ndarray, column: np.ndarray, sky: float = 0.0) -> np.ndarray:
    """``column[face]`` (H×W float32) for a uint8 face image and a per-face column (Nf,); SKY gets ``sky``."""
    tab = np.full(256, sky, np.float32)
    tab[: len(column)] = np.where(np.isfinite(column), column, 0.0)
    return cv2.LUT(face, tab)


def affine(face: np.ndarray, coef: np.ndarray, rig: Rig, sky: tuple[float, float, float] = (0.0, 0.0, 0.0)):
    """Per-face affine function of the ray coordinates: coef[face]·(X, Y, 1), H×W float32; coef (Nf, 3)."""
    big_x, big_y = rig.rays()
    out = lut1(face, coef[:, 0], sky[0])
    out *= big_x[None, :]
    out += lut1(face, coef[:, 1], sky[1]) * big_y[:, None]
    out += lut1(face, coef[:, 2], sky[2])
    return out


def _shade(faces: FaceSet, o, e1, e2, n_world, plane, wbuf, fbuf, gain, rig) -> np.ndarray:
    """Colour of every pixel: atlas luminance × face albedo × Lambert shading × gain, or sky. H×W×3 float32."""
    at = faces.atlas
    sky = fbuf == SKY
    # tx·w = (x0 − ½)·w + (ê1·d)/s − (ê1·o)/s·w, likewise ty with e2: per-face coefficients of (X, Y, 1).
    inv_w = np.reciprocal(np.maximum(wbuf, np.float32(1e-30)))  # sky: finite × coefficients 0 → texel (0, 0)
    maps = []
    for e, base in ((e1, at.x0), (e2, at.y0)):
        unit = e / np.linalg.norm(e, axis=1, keepdims=True) / at.texel[:, None]
        off = base - 0.5 - np.einsum("fi,fi->f", unit, o)
        coef = np.where(np.isfinite(plane), off[:, None] * plane, 0.0) + unit
        maps.append(affine(fbuf, coef, rig) * inv_w)
    lum = cv2.remap(at.image, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    lambert = np.clip(n_world @ faces.sun, 0.0, None)
    colour = faces.albedo * (0.45 + 0.7 * lambert)[:, None] * (200.0 * gain / LUM_SCALE)  # atlas is uint16
    chans = [lut1(fbuf, colour[:, c]) * lum for c in range(3)]
    if sky.any():
        rows = np.linspace(0.0, 1.0, rig.height, dtype=np.float32)[:, None]
        for c, (base, slope) in enumerate(((150.0, 60.0), (185.0, 45.0), (235.0, 15.0))):
            grad = np.broadcast_to(np.minimum((base + rows * slope) * np.float32(gain), 255.0), sky.shape)
            np.copyto(chans[c], grad, where=sky)
    return cv2.merge(chans)
