"""End-to-end generate vs teacher-only time, bytes vs KITTI PNGs, random-access read vs PNG decode.

Input: a multiview tree at 1242×375 built from the real KITTI pairs of shared/kitti_samples/A
(frames 00, 01, 02, ... cycle the 10/11 images), labelled by the opencv teacher. Prints JSON with machine().

    .venv/bin/python benchmarks/bench_generate.py [--seqs 2 --frames 4]
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks._machine import machine  # noqa: E402
from distill.generate import GenerateConfig, generate  # noqa: E402
from manifests.kitti_png import read_disp_png, read_flow_png, read_image, write_disp_png, write_flow_png  # noqa: E402
from manifests.store import LabelStore  # noqa: E402
from teachers.opencv import OpenCVTeacher  # noqa: E402

KITTI_A = Path(__file__).resolve().parents[2] / "shared" / "kitti_samples" / "A"


def build_tree(root: Path, seqs: int, frames: int) -> Path:
    d = root / "data_scene_flow_multiview" / "training"
    for cam in ("image_2", "image_3"):
        (d / cam).mkdir(parents=True)
        for s in range(seqs):
            src = ("000002", "000003")[s % 2]
            for t in range(frames):
                shutil.copy(KITTI_A / "training" / cam / f"{src}_{10 + t % 2}.png", d / cam / f"{s:06d}_{t:02d}.png")
    return root


def teacher_only(store: LabelStore) -> float:
    """Seconds per sample of OpenCVTeacher.predict alone (images already decoded)."""
    teacher, times = OpenCVTeacher(), []
    for sid in store.ids():
        row = store.row(sid)
        ims = [read_image(row[k])[None] for k in ("l1", "r1", "l2", "r2")]
        t0 = time.perf_counter()
        teacher.predict(*ims)
        times.append(time.perf_counter() - t0)
    return float(np.mean(times))


def png_compare(store: LabelStore, tmp: Path) -> dict:
    png_bytes, png_read, h5_read = [], [], []
    for sid in store.ids():
        lab = store.read(sid)
        paths = [tmp / "d1.png", tmp / "d2.png", tmp / "flow.png"]
        write_disp_png(paths[0], lab.d1, lab.valid["d1"])
        write_disp_png(paths[1], lab.d2, lab.valid["d2"])
        write_flow_png(paths[2], lab.flow, lab.valid["flow"])
        png_bytes.append(sum(p.stat().st_size for p in paths))
        t0 = time.perf_counter()
        read_disp_png(paths[0]), read_disp_png(paths[1]), read_flow_png(paths[2])
        png_read.append(time.perf_counter() - t0)
    ids = store.ids()
    rng = np.random.default_rng(0)
    for i in rng.permutation(len(ids)):
        t0 = time.perf_counter()
        store.read(ids[int(i)])
        h5_read.append(time.perf_counter() - t0)
    shard_bytes = sum(store.shards().column("bytes").to_pylist()) / len(ids)
    return {"shard_bytes_per_sample": shard_bytes, "png_bytes_per_sample": float(np.mean(png_bytes)),
            "bytes_ratio_shard_over_png": shard_bytes / float(np.mean(png_bytes)),
            "read_ms_shard": 1000 * float(np.median(h5_read)), "read_ms_png": 1000 * float(np.median(png_read)),
            "read_speedup": float(np.median(png_read) / np.median(h5_read))}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seqs", type=int, default=2)
    ap.add_argument("--frames", type=int, default=4)
    args = ap.parse_args()
    out: dict = {"bench": "generate", "size": [1242, 375], "machine": machine(), "runs": []}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        root = build_tree(tmp / "kitti", args.seqs, args.frames)
        for workers in (1, 2):
            labels = tmp / f"labels{workers}"
            cfg = GenerateConfig(root=root, split="multiview", teacher="opencv", out=labels, workers=workers,
                                 shard_size=args.frames - 1)
            t0 = time.perf_counter()
            res = generate(cfg, quiet=True)
            wall = time.perf_counter() - t0
            rows = LabelStore(labels).table().to_pylist()
            t_teacher = float(np.mean([r["seconds_teacher"] for r in rows]))
            t_total = float(np.mean([r["seconds_total"] for r in rows]))
            out["runs"].append({"workers": workers, "samples": res.done, "wall_s": wall,
                                "wall_s_per_sample": wall / res.done, "task_s_per_sample": t_total,
                                "teacher_s_per_sample_in_task": t_teacher,
                                "task_overhead": t_total / t_teacher - 1})
            print(json.dumps(out["runs"][-1]), file=sys.stderr, flush=True)
        store = LabelStore(tmp / "labels1")
        out["teacher_only_s_per_sample"] = teacher_only(store)
        for r in out["runs"]:
            r["overhead_vs_teacher_only"] = r["task_s_per_sample"] / out["teacher_only_s_per_sample"] - 1
        out["storage"] = png_compare(store, tmp)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
