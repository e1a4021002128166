"""Write a synthetic KITTI tree (the layout of docs/discovery.md and docs/design.md's Data layout):

    OUT/data_scene_flow/training/{image_2,image_3}/<seq>_{10,11}.png
    OUT/data_scene_flow/training/{disp_occ_0,disp_noc_0,disp_occ_1,disp_noc_1,flow_occ,flow_noc,obj_map}/<seq>_10.png
    OUT/data_scene_flow/training/calib_cam_to_cam/<seq>.txt
    OUT/data_scene_flow_multiview/training/{image_2,image_3}/<seq>_00.png … _20.png
    OUT/synthetic_gt_multiview/training/<gt folder>/<seq>_00.png … _19.png   (dense GT of every pair)
    OUT/SYNTH.json                                                            (written last: tree complete)

data_scene_flow's GT mimics a LiDAR: none in the top ``lidar_top`` of the rows nor beyond
``lidar_range`` metres; the side folder keeps every measured pixel. Multiview frames 10 and 11 are
byte-identical to data_scene_flow's images.
"""

from __future__ import annotations

import json
import shutil
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict
from pathlib import Path

import numpy as np

from distill.kitti.model import GT_FOLDERS, GT_PAIR
from distill.labels.atomic import atomic_path, write_text_atomic
from distill.labels.calib import format_calib_cam_to_cam
from distill.synth.config import SynthConfig
from distill.synth.gt import PairGT
from distill.synth.pngio import write_disp, write_flow, write_image, write_obj_map
from distill.synth.sequence import Sequence

SIDE_DIR = "synthetic_gt_multiview"
DONE_FILE = "SYNTH.json"
PENDING_FILE = ".SYNTH.pending.json"  # the configuration of a tree being written (gone once SYNTH.json is)
FORMAT = 1


def lidar_mask(gt: PairGT, cfg: SynthConfig) -> np.ndarray:
    """Where a KITTI-like LiDAR would have measured: rows ≥ lidar_top·H and depth ≤ lidar_range."""
    rows = np.arange(gt.occ.shape[0])[:, None] >= int(round(cfg.lidar_top * gt.occ.shape[0]))
    return rows & (gt.depth <= cfg.lidar_range)


def gt_maps(gt: PairGT, keep: np.ndarray | None = None) -> dict[str, tuple]:
    """GT folder name → (writer, array, valid) of one pair; ``keep`` restricts every mask."""
    k = True if keep is None else keep
    occ = gt.occ & k
    return {
        "disp_occ_0": (write_disp, gt.d1, occ),
        "disp_noc_0": (write_disp, gt.d1, gt.noc_d1 & k),
        "disp_occ_1": (write_disp, gt.d2, occ),
        "disp_noc_1": (write_disp, gt.d2, gt.noc_d2 & k),
        "flow_occ": (write_flow, gt.flow, occ),
        "flow_noc": (write_flow, gt.flow, gt.noc_flow & k),
        "obj_map": (write_obj_map, gt.obj_map, None),
    }


def _dirs(out: Path) -> dict[str, Path]:
    train = out / "data_scene_flow" / "training"
    mv = out / "data_scene_flow_multiview" / "training"
    side = out / SIDE_DIR / "training"
    d = {"train": train, "mv": mv, "side": side}
    for name in ("image_2", "image_3", "calib_cam_to_cam", *GT_FOLDERS):
        (train / name).mkdir(parents=True, exist_ok=True)
    for name in ("image_2", "image_3"):
        (mv / name).mkdir(parents=True, exist_ok=True)
    for name in GT_FOLDERS:
        (side / name).mkdir(parents=True, exist_ok=True)
    return d


def _write_gt(pool, folder: Path, name: str, maps: dict[str, tuple]) -> list:
    jobs = []
    for gtf, (fn, arr, valid) in maps.items():
        args = (folder / gtf / name, arr) if valid is None else (folder / gtf / name, arr, valid)
        jobs.append(pool.submit(fn, *args))
    return jobs


def write_sequence(out: Path, cfg: SynthConfig, seq: int, pool: ThreadPoolExecutor) -> None:
    """Render sequence ``seq`` and write all its files under ``out`` (PNG encoding on ``pool``)."""
    d = _dirs(out)
    s = Sequence.build(cfg, seq)
    with atomic_path(d["train"] / "calib_cam_to_cam" / f"{seq:06d}.txt", fsync=False) as tmp:
        tmp.write_text(format_calib_cam_to_cam(s.rig.calib()), encoding="utf-8")
    jobs = []
    for fr in s.frames():
        name = f"{seq:06d}_{fr.t:02d}.png"
        jobs.append(pool.submit(write_image, d["mv"] / "image_2" / name, fr.left.image))
        jobs.append(pool.submit(write_image, d["mv"] / "image_3" / name, fr.right.image))
        if fr.gt is not None:
            jobs += _write_gt(pool, d["side"], name, gt_maps(fr.gt))
            if fr.t == GT_PAIR:
                jobs += _write_gt(pool, d["train"], f"{seq:06d}_10.png", gt_maps(fr.gt, lidar_mask(fr.gt, cfg)))
        jobs = [j for j in jobs if not j.done() or j.result()]  # drop finished ones (re-raising their errors)
        while len(jobs) > 48:  # bound the frames held in memory while the encoders catch up
            jobs.pop(0).result()
    for j in jobs:
        j.result()
    for t in (GT_PAIR, GT_PAIR + 1):  # data_scene_flow's images are the multiview frames, byte for byte
        for cam in ("image_2", "image_3"):
            src = d["mv"] / cam / f"{seq:06d}_{t:02d}.png"
            dst = d["train"] / cam / f"{seq:06d}_{t:02d}.png"
            with atomic_path(dst, fsync=False) as tmp:  # as pngio.write_png: SYNTH.json marks completion
                shutil.copyfile(src, tmp)


def generate_tree(out: Path, cfg: SynthConfig, progress=None, threads: int = 2) -> Path:
    """Write the synthetic KITTI tree for ``cfg`` under ``out`` and return ``out``.

    ``progress(seq_index, n_sequences)`` is called after each sequence. SYNTH.json (config, format)
    is written last, so a tree without it is incomplete; until then .SYNTH.pending.json holds the configuration
    being written, so that a run stopped part-way (killed, disk full) is finished by the same command.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    done = out / DONE_FILE
    if done.exists():
        done.unlink()  # being rewritten: no longer complete
    write_text_atomic(out / PENDING_FILE, json.dumps({"config": asdict(cfg)}))
    with ThreadPoolExecutor(max(1, threads)) as pool:
        for i in range(cfg.sequences):
            write_sequence(out, cfg, i, pool)
            if progress is not None:
                progress(i + 1, cfg.sequences)
    meta = {"format": FORMAT, "generator": "distill.synth", "config": asdict(cfg), "gt_pair": GT_PAIR,
            "side_gt": f"{SIDE_DIR}/training"}
    write_text_atomic(done, json.dumps(meta, indent=2) + "\n")
    (out / PENDING_FILE).unlink(missing_ok=True)
    return out


def read_meta(out: Path) -> dict | None:
    """The SYNTH.json of a finished tree, or None."""
    p = Path(out) / DONE_FILE
    return json.loads(p.read_text()) if p.is_file() else None


def pending_config(out: Path) -> dict | None:
    """The configuration of a tree whose writing stopped part-way, or None."""
    p = Path(out) / PENDING_FILE
    try:
        return json.loads(p.read_text())["config"] if p.is_file() else None
    except (ValueError, KeyError, TypeError):
        return None
