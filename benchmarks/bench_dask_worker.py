"""The opencv teacher in a bare process vs a dask LocalCluster worker, with dask's defaults and with distill's.

    .venv/bin/python benchmarks/bench_dask_worker.py [--rounds 3] [--reps 5]

Each round times the same job (OpenCVTeacher.predict on the real KITTI pair 000002 10→11, 1242×375, 2 OpenCV
threads; median of ``--reps`` calls after one warm-up) three ways, back to back: a fresh spawned process, a worker
of a LocalCluster with dask's default configuration (its nanny's MALLOC_TRIM_THRESHOLD_=65536, the 10 ms
profiler, 20 ms ticks), and a worker set up as ``distill generate`` sets it up (distill.generate.engine
.worker_environ). Prints one JSON object with distill.machine.machine().
"""

from __future__ import annotations

import argparse
import contextlib
import json
import multiprocessing as mp
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from distill.machine import machine  # noqa: E402

KITTI_A = Path(__file__).resolve().parents[1] / "tests" / "data" / "kitti_samples" / "A" / "training"


def job(reps: int, threads: int = 2) -> float:
    """Median seconds of one teacher call, in whatever process runs this."""
    import cv2
    import numpy as np

    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    from distill.labels.kitti_png import read_image
    from distill.teachers.opencv import OpenCVTeacher

    cv2.setNumThreads(threads)
    ims = [read_image(KITTI_A / cam / f"000002_{t}.png")[None]
           for t, cam in ((10, "image_2"), (10, "image_3"), (11, "image_2"), (11, "image_3"))]
    teacher = OpenCVTeacher()
    teacher.predict(*ims)
    times = []
    for _ in range(reps):
        t0 = time.perf_counter()
        teacher.predict(*ims)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def in_cluster(reps: int, distill_setup: bool) -> float:
    from distributed import Client, LocalCluster

    from distill.generate.engine import worker_environ

    setup = worker_environ("2") if distill_setup else contextlib.nullcontext()
    with setup, LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                             dashboard_address="127.0.0.1:0") as cluster, Client(cluster) as client:
        return client.submit(job, reps, pure=False).result()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    rounds = []
    for _ in range(args.rounds):
        with mp.get_context("spawn").Pool(1) as pool:
            bare = pool.apply(job, (args.reps,))
        row = {"bare_process_s": bare, "dask_default_s": in_cluster(args.reps, False),
               "dask_distill_s": in_cluster(args.reps, True)}
        rounds.append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)
    ratio = {k: sorted(r[k] / r["bare_process_s"] for r in rounds)[len(rounds) // 2]
             for k in ("dask_default_s", "dask_distill_s")}
    print(json.dumps({"benchmark": "dask_worker", "rounds": rounds, "median_ratio_vs_bare": ratio,
                      "machine": machine()}, indent=1))


if __name__ == "__main__":
    main()
