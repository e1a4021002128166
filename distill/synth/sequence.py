"""One synthetic sequence: the scene, its atlas, and frames rendered in order with the GT of each pair.

Frames are produced as a stream (only frames t and t+1 are held), so a full-size sequence needs
~100 MB whatever its length.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from distill.synth.config import KITTI_SIZE, SynthConfig
from distill.synth.gt import PairGT, pair_gt
from distill.synth.renderer import FaceSet, View, render_view
from distill.synth.rig import Rig
from distill.synth.scene import Scene, make_scene
from distill.synth.texture import build_atlas


@dataclass
class Frame:
    """Frame t: left/right views, and the GT of the pair t → t+1 (None for the last frame)."""

    t: int
    left: View
    right: View
    gt: PairGT | None


@dataclass(frozen=True)
class Sequence:
    """A drawn sequence: rig, scene, faces (with atlas) and the exposure gain of every (frame, view)."""

    seq: int
    cfg: SynthConfig
    rig: Rig
    scene: Scene
    faces: FaceSet
    gains: np.ndarray  # (frames, 2)

    @classmethod
    def build(cls, cfg: SynthConfig, seq: int) -> Sequence:
        rng = np.random.default_rng([cfg.seed, seq, 0])
        scene = make_scene(rng, cfg.frames)
        arr = scene.arrays()
        atlas = build_atlas(scene.texture, arr["e1"], arr["e2"], coarsen=KITTI_SIZE[0] / cfg.width)
        sun = np.array([rng.uniform(-0.6, 0.6), -1.0, rng.uniform(-0.5, 0.5)])
        faces = FaceSet.from_scene(scene, atlas, sun / np.linalg.norm(sun))
        # illumination: a smooth random walk of the exposure, and a right camera that differs a little
        walk = np.cumsum(rng.standard_normal(cfg.frames)) * 0.35 + rng.standard_normal() * 0.5
        gains = 1.0 + cfg.illumination * np.stack([walk, walk + rng.uniform(-1.0, 1.0)], axis=1)
        return cls(seq, cfg, Rig.kitti_like(cfg.width, cfg.height), scene, faces, np.clip(gains, 0.5, 1.5))

    def render(self, t: int, rng: np.random.Generator | None = None) -> tuple[View, View]:
        """(left, right) views of frame t; sensor noise from ``rng`` (None: noise-free)."""
        sigma = self.cfg.noise_sigma
        return tuple(
            render_view(self.scene, self.faces, self.rig, t, v, float(self.gains[t, v]), rng, sigma) for v in (0, 1)
        )

    def frames(self) -> Iterator[Frame]:
        """Frames 0 … frames−1 in order, each with the dense GT of its pair to the next frame."""
        rng = np.random.default_rng([self.cfg.seed, self.seq, 1])
        cur = self.render(0, rng)
        for t in range(self.cfg.frames):
            if t + 1 == self.cfg.frames:
                yield Frame(t, cur[0], cur[1], None)
                break
            nxt = self.render(t + 1, rng)
            gt = pair_gt(self.scene, self.faces.obj, self.rig, t, cur[0], cur[1], nxt[0], nxt[1])
            yield Frame(t, cur[0], cur[1], gt)
            cur = nxt
