"""Training-loader throughput: augmented 896×320 samples/s with N DataLoader workers, images from PNGs vs shards.

    .venv/bin/python benchmarks/bench_loader.py [--root KITTI] [--labels DIR] [--workers 2] [--batches 120]
                                                [--batch 4] [--repeats 1]

Labels: ``distill generate --split training --teacher gt`` of ROOT (default: the real KITTI samples in
tests/data/kitti_samples/A, 1242×375), once plain and once with ``--store-images``, into DIR/plain and DIR/images
(a temp folder unless --labels; an existing DIR is reused). Each source then runs the ablation augmentation
(reflect-pad 1280×384, crop 896×320, colour, zoom) through distill.training.data.TrainDataset + StepSampler + DataLoader
(distill.training.data.batches, the trainer's loader, when it exists) and delivers float32 [0, 1] images in the main
process, as the trainer does (distill.training.data.images_to_float when the dataset ships uint8), in a process that
keeps freed memory as ``distill train`` does; the first 3 batches are warm-up. ``--images shard`` times one
source only (A/B runs of two checkouts on the same labels).
Also times one sample in-process (no workers). Sources alternate ``--repeats`` times; the load average is
recorded around every run (the machine is shared). Prints one JSON object.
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
from distill.machine import machine  # noqa: E402

WARMUP = 3


def _generate(root: Path, out: Path, store_images: bool) -> None:
    if (out / "manifest").exists():
        return
    cmd = [sys.executable, "-m", "distill", "generate", "--root", str(root), "--split", "training", "--teacher", "gt",
           "--out", str(out), "--workers", "0"] + (["--store-images"] if store_images else [])
    subprocess.run(cmd, check=True, cwd=REPO, capture_output=True)


def _dataset(labels: Path, root: Path, images: str):
    from distill.labels.store import LabelStore
    from distill.training.augment import Augment
    from distill.training.data import StoreItem, StoreSource, TrainDataset

    store = LabelStore(labels)
    items = [StoreItem("gt", i) for i in store.ids()]
    return TrainDataset(StoreSource({"gt": store}, items, root, images), Augment(), seed=0)


def _to_float(batch: dict) -> dict:
    import distill.training.data as data

    return data.images_to_float(batch) if hasattr(data, "images_to_float") else batch


def measure(labels: Path, root: Path, images: str, workers: int, batches: int, batch: int) -> dict:
    import torch
    from torch.utils.data import DataLoader

    import distill.training.data as data

    ds = _dataset(labels, root, images)
    sampler = data.StepSampler(len(ds), batch, WARMUP + batches, seed=0)
    load0 = os.getloadavg()[0]
    if hasattr(data, "batches"):  # the trainer's loader (pooled batch slots)
        it = iter(data.batches(ds, sampler, workers))
    else:
        if hasattr(data, "loader_kwargs"):
            kw = data.loader_kwargs(workers)
        else:
            kw = {"num_workers": workers, "prefetch_factor": 4 if workers else None}
        it = iter(DataLoader(ds, batch_sampler=sampler, **kw))
    for _ in range(WARMUP):
        b = _to_float(next(it))
    t0 = time.perf_counter()
    n = 0
    for b in it:
        b = _to_float(b)
        n += b["l1"].shape[0]
    dt = time.perf_counter() - t0
    assert tuple(b["l1"].shape[-2:]) == (320, 896) and b["l1"].dtype == torch.float32
    return {"images": images, "samples": n, "seconds": round(dt, 3), "samples_per_s": round(n / dt, 2),
            "load_avg_1min": [round(load0, 2), round(os.getloadavg()[0], 2)]}


def in_process(labels: Path, root: Path, images: str, n: int = 10) -> dict:
    """Seconds per sample in this process (1 torch/cv2 thread): source.load alone, and the whole item."""
    import cv2
    import torch

    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    ds = _dataset(labels, root, images)
    ds[(0, 0, 0)]
    t0 = time.perf_counter()
    for i in range(n):
        ds.source.load(i % len(ds))
    t1 = time.perf_counter()
    for i in range(n):
        _to_float({k: v[None] for k, v in ds[(i % len(ds), 0, i)].items()})
    t2 = time.perf_counter()
    return {"images": images, "load_ms": round((t1 - t0) / n * 1e3, 1), "item_ms": round((t2 - t1) / n * 1e3, 1)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=REPO / "tests" / "data" / "kitti_samples" / "A")
    ap.add_argument("--labels", type=Path, default=None, help="folder for (or with) the generated labels")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--batches", type=int, default=120)  # 480 samples: 30-batch runs moved by ±15 %
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--images", default="kitti,shard", help="sources to time, comma-separated")
    args = ap.parse_args()
    os.environ.setdefault("OMP_NUM_THREADS", "1")  # workers are processes; no thread oversubscription inside them
    try:  # as distill.training.run does for a training process
        from distill.labels.memory import keep_freed_memory

        keep_freed_memory()
    except ImportError:  # an older checkout (A/B runs)
        pass
    with tempfile.TemporaryDirectory() as tmp:
        base = args.labels or Path(tmp)
        plain, with_images = base / "plain", base / "images"
        _generate(args.root, plain, False)
        _generate(args.root, with_images, True)
        sources = [s for s in ("kitti", "shard") if s in args.images.split(",")]
        labels = {"kitti": plain, "shard": with_images}
        runs = [measure(labels[s], args.root, s, args.workers, args.batches, args.batch)
                for _ in range(args.repeats) for s in sources]
        single = [in_process(labels[s], args.root, s) for s in sources]
    best = {s: max(r["samples_per_s"] for r in runs if r["images"] == s) for s in sources}
    print(json.dumps({"benchmark": "loader", "crop": [896, 320], "pad_to": [1280, 384], "workers": args.workers,
                      "batch": args.batch, "root": str(args.root), "runs": runs, "in_process": single,
                      "best_samples_per_s": best, "faster": max(best, key=best.get), "goal_samples_per_s": 60,
                      "machine": machine()}, indent=1))


if __name__ == "__main__":
    main()
