"""One synthetic sequence: the scene, its atlas, and frames rendered in order with the GT of each pair.

Frames are produced as a stream (only frames t and t+1 are held), so a full-size sequence needs
~100 MB whatever its length.
"""

from __future__ import annotations

from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass

import numpy as np

from distill.synth.config import KITTI_SIZE, SynthConfig
from distill.synth.gt import PairGT, pair_gt
from distill.synth.noise import NoisePool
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

    def noise_pool(self, rng: np.random.Generator) -> NoisePool | None:
        """The sensor-noise pool of this sequence drawn from ``rng`` (None when noise_sigma is 0)."""
        if self.cfg.noise_sigma <= 0:
            return None
        return NoisePool(rng, self.rig.height, self.rig.width, self.cfg.noise_sigma)

    def render(self, t: int, rng: np.random.Generator | None = None,
               noise: NoisePool | None = None) -> tuple[View, View]:
        """(left, right) views of frame t; sensor noise from ``noise`` (drawn from ``rng`` if not given)
        at offsets drawn from ``rng`` (None: noise-free)."""
        if rng is not None and noise is None:
            noise = self.noise_pool(rng)
        return tuple(
            render_view(self.scene, self.faces, self.rig, t, v, float(self.gains[t, v]), rng, noise) for v in (0, 1)
        )

    def frames(self, overlap: bool = True) -> Iterator[Frame]:
        """Frames 0 … frames−1 in order, each with the dense GT of its pair to the next frame.

        ``overlap``: compute the GT of pair (t, t+1) on a helper thread while frame t+2 renders (numpy and
        OpenCV release the GIL in their loops); the output is the same either way. Every frame is
        rendered once: frame t+1's views serve pair t as its second frame and pair t+1 as its first.
        """
        rng = np.random.default_rng([self.cfg.seed, self.seq, 1])
        noise = self.noise_pool(rng)
        n = self.cfg.frames
        views = [self.render(0, rng, noise), self.render(1, rng, noise)]  # frames t and t+1

        def gt(t: int, cur, nxt) -> PairGT:
            return pair_gt(self.scene, self.faces.obj, self.rig, t, cur[0], cur[1], nxt[0], nxt[1])

        with ThreadPoolExecutor(1, thread_name_prefix="synth-gt") if overlap else nullcontext() as pool:
            for t in range(n - 1):
                cur, nxt = views
                job = pool.submit(gt, t, cur, nxt) if overlap else None
                after = self.render(t + 2, rng, noise) if t + 2 < n else None
                yield Frame(t, cur[0], cur[1], job.result() if overlap else gt(t, cur, nxt))
                views = [nxt, after]
        yield Frame(n - 1, views[0][0], views[0][1], None)
