"""Training-loader throughput: augmented 896×320 samples/s with N DataLoader workers, images from PNGs vs shards.

    .venv/bin/python benchmarks/bench_loader.py [--root KITTI] [--workers 2] [--batches 30] [--batch 4]

Labels: ``distill generate --split training --teacher gt`` of ROOT (default: the real KITTI samples in
../shared/kitti_samples/A, 1242×375), once plain and once with ``--store-images``, into a temp folder. Each
source then runs the ablation augmentation (reflect-pad 1280×384, crop 896×320, colour, zoom) through
students.data.TrainDataset + StepSampler + DataLoader; the first 3 batches are warm-up. Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))
from benchmarks._machine import machine  # noqa: E402

WARMUP = 3


def _generate(root: Path, out: Path, store_images: bool) -> None:
    cmd = [sys.executable, "-m", "distill", "generate", "--root", str(root), "--split", "training", "--teacher", "gt",
           "--out", str(out), "--workers", "0"] + (["--store-images"] if store_images else [])
    subprocess.run(cmd, check=True, cwd=REPO, capture_output=True)


def measure(labels: Path, root: Path, images: str, workers: int, batches: int, batch: int) -> dict:
    import torch
    from torch.utils.data import DataLoader

    from manifests.store import LabelStore
    from students.data import StepSampler, StoreItem, StoreSource, TrainDataset
    from students.stages import Augment

    store = LabelStore(labels)
    items = [StoreItem("gt", i) for i in store.ids()]
    ds = TrainDataset(StoreSource({"gt": store}, items, root, images), Augment(), seed=0)
    sampler = StepSampler(len(ds), batch, WARMUP + batches, seed=0)
    loader = DataLoader(ds, batch_sampler=sampler, num_workers=workers, prefetch_factor=4 if workers else None)
    it = iter(loader)
    for _ in range(WARMUP):
        b = next(it)
    t0 = time.perf_counter()
    n = 0
    for b in it:
        n += b["l1"].shape[0]
    dt = time.perf_counter() - t0
    assert tuple(b["l1"].shape[-2:]) == (320, 896) and b["l1"].dtype == torch.float32
    return {"images": images, "samples": n, "seconds": round(dt, 3), "samples_per_s": round(n / dt, 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=REPO.parent / "shared" / "kitti_samples" / "A")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--batches", type=int, default=30)
    ap.add_argument("--batch", type=int, default=4)
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # workers are processes; no thread oversubscription inside them
    with tempfile.TemporaryDirectory() as tmp:
        plain, with_images = Path(tmp) / "plain", Path(tmp) / "images"
        _generate(args.root, plain, False)
        _generate(args.root, with_images, True)
        runs = [measure(plain, args.root, "kitti", args.workers, args.batches, args.batch),
                measure(with_images, args.root, "shard", args.workers, args.batches, args.batch)]
    best = max(runs, key=lambda r: r["samples_per_s"])
    print(json.dumps({"benchmark": "loader", "crop": [896, 320], "pad_to": [1280, 384], "workers": args.workers,
                      "batch": args.batch, "root": str(args.root), "runs": runs, "faster": best["images"],
                      "goal_samples_per_s": 60, "machine": machine()}, indent=1))


if __name__ == "__main__":
    main()
