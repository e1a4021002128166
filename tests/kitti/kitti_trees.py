"""Tiny real KITTI-layout trees for discovery tests (decodable PNGs written by the project's codecs)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from distill.labels.kitti_png import write_disp_png, write_flow_png, write_image, write_obj_map

W, H = 24, 8
GT6 = ("disp_occ_0", "disp_noc_0", "disp_occ_1", "disp_noc_1", "flow_occ", "flow_noc")


def image(path: Path, w: int = W, h: int = H, seed: int = 0) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    write_image(path, np.random.default_rng(seed).integers(0, 256, (h, w, 3), dtype=np.uint8))
    return path


def gt_file(path: Path, folder: str, w: int = W, h: int = H) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    if folder.startswith("disp"):
        write_disp_png(path, np.full((h, w), 7.5, np.float32))
    elif folder.startswith("flow"):
        write_flow_png(path, np.full((h, w, 2), 1.25, np.float32))
    else:
        write_obj_map(path, np.zeros((h, w), np.uint8))
    return path


def scene_flow_split(d: Path, seqs=(0, 1, 2), gt=GT6, calib: bool = False, frames=(10, 11)) -> Path:
    """``d/image_{2,3}/<seq>_<ff>.png`` for every frame, GT folders at frame 10, optional calib."""
    for seq in seqs:
        for f in frames:
            for cam in ("image_2", "image_3"):
                image(d / cam / f"{seq:06d}_{f:02d}.png", seed=seq * 100 + f)
        for g in gt:
            gt_file(d / g / f"{seq:06d}_10.png", g)
        if calib:
            (d / "calib_cam_to_cam").mkdir(parents=True, exist_ok=True)
            (d / "calib_cam_to_cam" / f"{seq:06d}.txt").write_text(CALIB)
    return d


def multiview_split(d: Path, seqs=(0, 1)) -> Path:
    return scene_flow_split(d, seqs, gt=(), frames=range(21))


CALIB = "P_rect_02: 7.2e+02 0 6.0e+02 4.4e+01 0 7.2e+02 1.7e+02 0 0 0 1 0\n" \
        "P_rect_03: 7.2e+02 0 6.0e+02 -3.3e+02 0 7.2e+02 1.7e+02 0 0 0 1 0\n"
