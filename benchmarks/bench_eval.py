"""Time ``evaluate_dirs`` on 200 full-size KITTI images (target: ≤ 60 s on the 2-core reference machine).

GT: the two real sequences of kitti_samples/A, duplicated to ids 000000..000199 (symlinks). Predictions:
GT + Gaussian noise with a random 30 % of pixels missing for disp_1/flow, and the real Sliverk disp_0
with random holes, so the devkit interpolation has real work; each id gets its own noise. Only the
evaluation is timed, not writing the inputs.

    .venv/bin/python benchmarks/bench_eval.py [--images 200] [--workers N]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from distill.kitti import REQUIRED_GT as GT_FOLDERS  # noqa: E402  (the six scored GT folders)
from distill.labels.kitti_png import read_disp_png, read_flow_png, write_disp_png, write_flow_png  # noqa: E402
from distill.machine import machine  # noqa: E402
from distill.metrics import evaluate_dirs, interpolate_disparity  # noqa: E402

SAMPLES = Path(__file__).resolve().parents[1] / "tests" / "data" / "kitti_samples" / "A"


def build(root: Path, n: int, seed: int = 0) -> tuple[Path, Path]:
    rng = np.random.default_rng(seed)
    gt, pred = root / "gt", root / "pred"
    src = [2, 3]
    base = {
        s: {
            "disp_0": read_disp_png(SAMPLES / f"eval_case/pred/disp_0/{s:06d}_10.png"),
            "disp_1": read_disp_png(SAMPLES / f"training/disp_occ_1/{s:06d}_10.png"),
            "flow": read_flow_png(SAMPLES / f"training/flow_occ/{s:06d}_10.png"),
        }
        for s in src
    }
    for f in GT_FOLDERS:
        (gt / f).mkdir(parents=True)
    for f in ("disp_0", "disp_1", "flow"):
        (pred / f).mkdir(parents=True)
    for i in range(n):
        s = src[i % 2]
        name = f"{i:06d}_10.png"
        for f in GT_FOLDERS:
            (gt / f / name).symlink_to(SAMPLES / "training" / f / f"{s:06d}_10.png")
        d0, v0 = base[s]["disp_0"]
        write_disp_png(pred / "disp_0" / name, d0 + rng.normal(0, 0.5, d0.shape), v0 & (rng.random(v0.shape) > 0.1))
        d1, v1 = base[s]["disp_1"]
        write_disp_png(pred / "disp_1" / name, d1 + rng.normal(0, 1.5, d1.shape), v1 & (rng.random(v1.shape) < 0.7))
        fl, vf = base[s]["flow"]
        write_flow_png(pred / "flow" / name, fl + rng.normal(0, 2, fl.shape), vf & (rng.random(vf.shape) < 0.7))
    return gt, pred


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--images", type=int, default=200)
    ap.add_argument("--workers", type=int, default=None)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        gt, pred = build(Path(tmp), args.images)
        t_build = time.perf_counter() - t0
        t0, c0 = time.perf_counter(), time.process_time()
        result = evaluate_dirs(gt, pred, workers=args.workers)
        seconds, cpu = time.perf_counter() - t0, time.process_time() - c0
    d, v = read_disp_png(SAMPLES / "training/disp_occ_0/000002_10.png")
    t0 = time.perf_counter()
    for _ in range(20):
        interpolate_disparity(d, v)
    ipol_ms = (time.perf_counter() - t0) / 20 * 1000
    print(json.dumps({
        "benchmark": "eval_200_images",
        "images": args.images,
        "size": [int(d.shape[1]), int(d.shape[0])],
        "seconds": round(seconds, 2),
        "ms_per_image": round(seconds / args.images * 1000, 1),
        "cpu_seconds": round(cpu, 2),  # all threads; a load-independent figure on a shared machine
        "load_avg_1min": round(os.getloadavg()[0], 2),
        "target_seconds": 60,
        "within_target": seconds <= 60 * args.images / 200,
        "workers": args.workers or min(4, os.cpu_count() or 1),
        "interpolate_disparity_ms": round(ipol_ms, 2),
        "setup_seconds": round(t_build, 1),
        "sf_all": result.rates("scene_flow_occ")["all"],
        "machine": machine(),
    }, indent=2))


if __name__ == "__main__":
    main()
