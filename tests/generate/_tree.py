"""Tiny KITTI-layout trees for generate tests (written with the project's own PNG codecs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from distill.labels.kitti_png import write_image


def make_multiview(root: Path, seqs: int = 2, frames: int = 3, w: int = 64, h: int = 32, seed: int = 0) -> Path:
    """data_scene_flow_multiview/training/image_{2,3}/<seq>_<tt>.png with random textures."""
    rng = np.random.default_rng(seed)
    d = root / "data_scene_flow_multiview" / "training"
    for cam in ("image_2", "image_3"):
        (d / cam).mkdir(parents=True, exist_ok=True)
        for s in range(seqs):
            for t in range(frames):
                img = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
                write_image(d / cam / f"{s:06d}_{t:02d}.png", img)
    return root
