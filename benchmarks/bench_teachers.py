"""Seconds per sample at 1242×375 for every registered teacher; JSON on stdout.

    .venv/bin/python benchmarks/bench_teachers.py                    # CPU, every teacher
    .venv/bin/python benchmarks/bench_teachers.py --device cuda      # GPU run (netdef teachers; opencv stays CPU)
    .venv/bin/python benchmarks/bench_teachers.py --teachers opencv --repeats 5

Inputs are the real KITTI images when ``--root`` holds them (L1, R1, L2, R2 of the first training sample),
else a seeded random texture. netdef teachers run with random weights when none are given (speed does
not depend on the values). A teacher that cannot be built is listed with ``skipped: <reason>``.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from distill.machine import machine  # noqa: E402
from distill.teachers.registry import get_teacher, list_teachers  # noqa: E402

H, W = 375, 1242


def inputs(root: Path | None, batch: int) -> tuple[np.ndarray, ...]:
    """Four N×375×1242×3 uint8 RGB batches."""
    if root is not None:
        from distill.kitti import list_samples
        from distill.labels.kitti_png import read_image

        s = list_samples(root, "training")[0]
        imgs = [read_image(p) for p in (s.l1, s.r1, s.l2, s.r2)]
        if all(i.shape == (H, W, 3) for i in imgs):
            return tuple(np.repeat(i[None], batch, axis=0) for i in imgs)
    rng = np.random.default_rng(0)
    base = rng.integers(0, 256, (H, W + 16, 3), dtype=np.uint8)
    views = [base[:, 8 : 8 + W], base[:, 0:W], base[:, 10 : 10 + W], base[:, 1 : 1 + W]]
    return tuple(np.repeat(np.ascontiguousarray(v)[None], batch, axis=0) for v in views)


def _sync(device: str) -> None:
    if device.startswith("cuda") and "torch" in sys.modules:
        sys.modules["torch"].cuda.synchronize()


def bench(name: str, device: str, batch: int, repeats: int, imgs: tuple[np.ndarray, ...]) -> dict:
    # Weighted teachers without weights label with random ones here: their speed does not depend on the values.
    kwargs = {"device": device} if name == "opencv" else {"device": device, "allow_random": True}
    try:
        teacher = get_teacher(name, **kwargs)
        info = teacher.info()
        teacher.predict(*(a[:1] for a in imgs))  # warm-up (cuDNN autotune, allocator, OpenCV thread pool)
        _sync(device)
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            teacher.predict(*imgs)
            _sync(device)
            times.append((time.perf_counter() - t0) / batch)
    except Exception as e:  # missing module, no CUDA, out of memory: report it, do not fail the whole run
        return {"teacher": name, "skipped": f"{type(e).__name__}: {e}"}
    return {
        "teacher": name,
        "device": info.device,
        "parameters": info.parameters,
        "weights_loaded": info.weights_loaded,
        "batch": batch,
        "repeats": repeats,
        "seconds_per_sample_median": round(float(np.median(times)), 4),
        "seconds_per_sample_min": round(float(np.min(times)), 4),
    }


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--teachers", default=None, help="comma list (default: every registered teacher)")
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--root", type=Path, default=None, help="KITTI tree for real inputs")
    ap.add_argument("--torch-threads", type=int, default=0, help="torch.set_num_threads for CPU runs (0: leave)")
    args = ap.parse_args(argv)
    if args.torch_threads:
        import torch

        torch.set_num_threads(args.torch_threads)
    names = args.teachers.split(",") if args.teachers else list_teachers()
    imgs = inputs(args.root, args.batch)
    results = []
    for name in names:
        print(f"bench {name} on {args.device}", file=sys.stderr, flush=True)
        results.append(bench(name, args.device, args.batch, args.repeats, imgs))
        # each result on stderr as it comes: a run stopped at its time limit (device_check.sh) keeps what it had
        print(json.dumps(results[-1]), file=sys.stderr, flush=True)
    out = {"benchmark": "bench_teachers", "size": [W, H], "requested_device": args.device, "machine": machine()}
    print(json.dumps({**out, "results": results}, indent=1))


if __name__ == "__main__":
    main()
