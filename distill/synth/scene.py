"""A random street scene: road and sidewalks, buildings at varied setbacks, poles, an end-of-street
block, and independently moving rigid boxes (cars, a pedestrian). Everything is a planar rectangle
("face") attached to an object: object 0 is the static world, objects 1… move rigidly.

A face is (origin, e1, e2) in its object's local frame: the rectangle origin + a·e1 + b·e2, a, b ∈ [0, 1],
with an outward unit normal. Units: metres; frames as in rig.py (y down, road plane y = +camera height).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from distill.synth.rig import CAMERA_HEIGHT_M, EgoMotion, yaw_matrix

ROAD_Y = CAMERA_HEIGHT_M


@dataclass(frozen=True)
class Motion:
    """Rigid motion of one object: position p0 + v·t (world, m), heading yaw0 + yaw_rate·t (rad)."""

    p0: tuple[float, float, float]
    velocity: tuple[float, float, float]
    yaw0: float
    yaw_rate: float = 0.0

    def pose(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(R 3×3, T 3): local → world at frame t."""
        return yaw_matrix(self.yaw0 + self.yaw_rate * t), np.asarray(self.p0) + t * np.asarray(self.velocity)


@dataclass
class Scene:
    """Faces (arrays of length Nf) and the motions of objects 1…; ``texture[i]`` describes face i's look."""

    ego: EgoMotion
    motions: list[Motion] = field(default_factory=list)
    face_obj: list[int] = field(default_factory=list)
    origin: list[np.ndarray] = field(default_factory=list)
    e1: list[np.ndarray] = field(default_factory=list)
    e2: list[np.ndarray] = field(default_factory=list)
    normal: list[np.ndarray] = field(default_factory=list)
    albedo: list[np.ndarray] = field(default_factory=list)
    texture: list[dict] = field(default_factory=list)

    def add_face(self, obj: int, origin, e1, e2, normal, albedo, texture: dict) -> None:
        self.face_obj.append(obj)
        self.origin.append(np.asarray(origin, dtype=np.float64))
        self.e1.append(np.asarray(e1, dtype=np.float64))
        self.e2.append(np.asarray(e2, dtype=np.float64))
        self.normal.append(np.asarray(normal, dtype=np.float64))
        self.albedo.append(np.clip(np.asarray(albedo, dtype=np.float64), 0.02, 1.0))
        self.texture.append(texture)

    def add_box(self, obj: int, centre, half, albedo, texture: dict, skip=((1, 1),)) -> None:
        """An axis-aligned box (in its object's frame) as up to 6 faces; ``skip`` lists (axis, sign) of
        faces that can never be seen (default: the underside, which stands on the road)."""
        centre, half = np.asarray(centre, dtype=np.float64), np.asarray(half, dtype=np.float64)
        eye = np.eye(3)
        for a in range(3):
            b, c = [k for k in range(3) if k != a]
            for s in (-1.0, 1.0):
                if (a, int(s)) in skip:
                    continue
                o = centre + s * half[a] * eye[a] - half[b] * eye[b] - half[c] * eye[c]
                tex = dict(texture, face=(a, int(s)))
                self.add_face(obj, o, 2 * half[b] * eye[b], 2 * half[c] * eye[c], s * eye[a], albedo, tex)

    def arrays(self) -> dict[str, np.ndarray]:
        """Stacked face arrays: obj (Nf,), origin/e1/e2/normal/albedo (Nf, 3)."""
        out = {k: np.stack(getattr(self, k)) for k in ("origin", "e1", "e2", "normal", "albedo")}
        out["obj"] = np.asarray(self.face_obj, dtype=np.int32)
        return out

    def object_pose(self, obj: int, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(R, T) local → world of object ``obj`` at frame t (identity for the static world)."""
        if obj == 0:
            return np.eye(3), np.zeros(3)
        return self.motions[obj - 1].pose(t)


def _grey(rng, lo, hi, tint=0.04):
    g = rng.uniform(lo, hi)
    return g * (1.0 + rng.uniform(-tint, tint, size=3))


def make_scene(rng: np.random.Generator, frames: int) -> Scene:
    """Draw a street scene for ``frames`` frames from ``rng`` (deterministic for a seeded generator)."""
    ego = EgoMotion(
        speed=rng.uniform(0.4, 1.0),  # m/frame at 10 Hz: 14–36 km/h, KITTI-like city driving
        yaw_rate=rng.uniform(-0.006, 0.006),
        pitch_amp=rng.uniform(0.0, 0.004),
        pitch_phase=rng.uniform(0, 2 * np.pi),
    )
    sc = Scene(ego=ego)
    travel = ego.speed * (frames - 1)
    lane = rng.uniform(3.2, 3.8)
    z0, z_end = -12.0, travel + rng.uniform(55.0, 75.0)
    left_edge, right_edge = -1.5 * lane, 0.5 * lane
    walk_l, walk_r = rng.uniform(2.0, 4.0), rng.uniform(2.0, 4.0)
    up = (0.0, -1.0, 0.0)
    dz = (0.0, 0.0, z_end + 5 - z0)
    # Ground: road (asphalt with lane markings), two sidewalks (out to the building lines and beyond).
    sc.add_face(0, (left_edge, ROAD_Y, z0), (right_edge - left_edge, 0, 0), dz, up, _grey(rng, 0.25, 0.35),
                dict(kind="road", texel=0.04, lane=lane, seed=int(rng.integers(2**31))))
    for x_a, x_b in ((left_edge - 40.0, left_edge), (right_edge, right_edge + 40.0)):
        sc.add_face(0, (x_a, ROAD_Y, z0), (x_b - x_a, 0, 0), dz, up, _grey(rng, 0.45, 0.6),
                    dict(kind="noise", texel=0.08, amp=0.25, seed=int(rng.integers(2**31))))
    # Buildings on both sides: facades at varied setbacks, gaps that show the ones behind.
    for side, edge, walk in ((-1.0, left_edge, walk_l), (1.0, right_edge, walk_r)):
        z = z0
        while z < z_end:
            length = rng.uniform(6.0, 22.0)
            if rng.random() < 0.3:
                z += rng.uniform(2.0, 8.0)
            setback = rng.uniform(0.0, 5.0) if rng.random() < 0.8 else rng.uniform(8.0, 18.0)
            front = edge + side * (walk + setback)
            depth, height = rng.uniform(8.0, 15.0), rng.uniform(4.0, 20.0)
            cx = front + side * depth / 2
            r = rng.random()
            tex = (dict(kind="plain", texel=0.1, amp=0.01) if r < 0.15 else
                   dict(kind="facade", texel=0.05, amp=0.2, window=rng.uniform(1.0, 1.8),
                        floor=rng.uniform(2.8, 3.6)) if r < 0.7 else dict(kind="noise", texel=0.05, amp=0.35))
            albedo = rng.choice([[0.75, 0.68, 0.55], [0.6, 0.6, 0.62], [0.62, 0.35, 0.28], [0.85, 0.85, 0.8]])
            sc.add_box(0, (cx, ROAD_Y - height / 2, z + length / 2), (depth / 2, height / 2, length / 2),
                       albedo * rng.uniform(0.85, 1.1, 3), dict(tex, seed=int(rng.integers(2**31))),
                       skip=((1, 1), (1, -1), (0, int(side))))  # roof and back: never seen from the road
            z += length
    # The end of the street: a block across it (keeps every depth finite, disparity ≥ ~4 px at KITTI size).
    h_end = rng.uniform(10.0, 25.0)
    sc.add_box(0, (0.0, ROAD_Y - h_end / 2, z_end + 4.0), (40.0, h_end / 2, 4.0), _grey(rng, 0.5, 0.7, 0.15),
               dict(kind="facade", texel=0.08, amp=0.2, window=1.5, floor=3.2, seed=int(rng.integers(2**31))),
               skip=((1, 1), (1, -1), (2, 1)))
    # Poles at the kerbs: thin occluders.
    for _ in range(int(rng.integers(3, 8))):
        # at the building side of the sidewalk: passing a pole at 2 m would flow by > 200 px per frame
        x = (left_edge - walk_l + 0.4) if rng.random() < 0.5 else (right_edge + walk_r - 0.4)
        hgt = rng.uniform(3.0, 6.0)
        sc.add_box(0, (x, ROAD_Y - hgt / 2, rng.uniform(8.0, z_end - 5.0)), (0.12, hgt / 2, 0.12),
                   _grey(rng, 0.3, 0.5), dict(kind="noise", texel=0.02, amp=0.15, seed=int(rng.integers(2**31))),
                   skip=((1, 1), (1, -1)))
    _add_movers(sc, rng, lane, right_edge, walk_r, travel, frames)
    return sc


def _add_movers(sc: Scene, rng, lane: float, right_edge: float, walk: float, travel: float, frames: int) -> None:
    """4–7 moving boxes: a platoon ahead, oncoming cars (they pass and leave the frame), a crossing car,
    a pedestrian on the sidewalk. Speeds in m/frame (KITTI: 10 Hz)."""
    v_ego = sc.ego.speed
    platoon = v_ego * rng.uniform(0.9, 1.25)
    kinds = ["ahead", "oncoming", "crossing", "oncoming", "ahead", "pedestrian", "oncoming"]
    n = int(rng.integers(4, 8))
    z_ahead = rng.uniform(9.0, 18.0)
    for kind in kinds[:n]:
        drift = rng.uniform(-0.004, 0.004)
        if kind == "ahead":
            half = (rng.uniform(0.8, 0.95), rng.uniform(0.7, 0.85), rng.uniform(1.9, 2.3))
            p0, vel, yaw = (rng.uniform(-0.3, 0.3), 0.0, z_ahead), (0.0, 0.0, platoon), 0.0
            z_ahead += rng.uniform(12.0, 25.0)
        elif kind == "oncoming":
            half = (rng.uniform(0.8, 1.2), rng.uniform(0.7, 1.5), rng.uniform(1.9, 4.0))
            speed = rng.uniform(0.3, 0.8)
            # still ≥ 8 m ahead at the last frame: a car passing at 3 m would flow by > 200 px per frame
            p0 = (-lane + rng.uniform(-0.3, 0.3), 0.0, travel + speed * (frames - 1) + rng.uniform(8.0, 30.0))
            vel, yaw = (0.0, 0.0, -speed), np.pi
        elif kind == "crossing":
            half = (rng.uniform(0.8, 0.95), rng.uniform(0.7, 0.85), rng.uniform(1.9, 2.3))
            s = 1.0 if rng.random() < 0.5 else -1.0
            speed = rng.uniform(0.5, 0.9)
            zc = travel + rng.uniform(8.0, 20.0)
            p0 = (-s * speed * frames * rng.uniform(0.3, 0.6), 0.0, zc)
            vel, yaw = (s * speed, 0.0, 0.0), s * np.pi / 2
        else:  # pedestrian walking along the right sidewalk
            half = (0.3, 0.87, 0.25)
            p0 = (right_edge + walk * rng.uniform(0.6, 0.9), 0.0, rng.uniform(8.0, 25.0) + travel * 0.5)
            vel, yaw = (0.0, 0.0, rng.choice([-1.0, 1.0]) * rng.uniform(0.1, 0.15)), 0.0
        p0 = (p0[0], ROAD_Y - half[1], p0[2])
        sc.motions.append(Motion(p0, vel, yaw, drift))
        obj = len(sc.motions)
        hue = rng.uniform(0.1, 0.95, size=3)
        hue[rng.integers(3)] = rng.uniform(0.02, 0.2)  # saturated car paint
        tex = dict(kind="plain" if rng.random() < 0.3 else "car", texel=0.02, amp=0.12,
                   seed=int(rng.integers(2**31)))
        sc.add_box(obj, (0.0, 0.0, 0.0), half, hue, tex)
