"""Shard codec choice on real teacher output (the ecosystem.md §3.5 bench re-run on opencv labels).

Labels: the opencv teacher on the real KITTI pairs of shared/kitti_samples/A (1242×375), repeated to
``--n`` samples. For each filter chain: bytes per sample, write and random-read samples/s through
manifests.shard (u16 KITTI quantisation, bool masks, u8 confidences). Prints JSON with machine().

    .venv/bin/python benchmarks/bench_codecs.py [--n 12]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks._machine import machine  # noqa: E402
from manifests.codec import Filters  # noqa: E402
from manifests.kitti_png import read_image  # noqa: E402
from manifests.shard import ShardEntry, open_shard, read_labels, write_shard  # noqa: E402
from teachers.opencv import OpenCVTeacher  # noqa: E402

CHAINS = [Filters("none", 0, False), Filters("gzip", 1), Filters("gzip", 4), Filters("lzf", 0), Filters("zstd", 3),
          Filters("blosc2-zstd", 3), Filters("blosc2-lz4", 5)]


def teacher_labels(root: Path) -> list:
    img = root / "training"
    teacher = OpenCVTeacher()
    out = []
    for seq in ("000002", "000003"):
        ims = [read_image(img / f"image_{c}" / f"{seq}_{t}.png")[None] for t, c in
               (("10", 2), ("10", 3), ("11", 2), ("11", 3))]
        out += teacher.predict(*ims)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=12)
    ap.add_argument("--root", default=str(Path(__file__).resolve().parents[2] / "shared/kitti_samples/A"))
    args = ap.parse_args()
    base = teacher_labels(Path(args.root))
    labels = [base[i % len(base)] for i in range(args.n)]
    rng = np.random.default_rng(0)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for chain in CHAINS:
            path = Path(tmp) / f"{chain.name}.h5"
            t0 = time.perf_counter()
            info = write_shard(path, [ShardEntry(f"s{i}", lab) for i, lab in enumerate(labels)], chain)
            tw = time.perf_counter() - t0
            order = rng.permutation(args.n)
            t0 = time.perf_counter()
            with open_shard(path) as f:
                for i in order:
                    read_labels(f, int(i))
            tr = time.perf_counter() - t0
            results.append(dict(codec=chain.name, bytes_per_sample=info.bytes // args.n,
                                write_samples_s=round(args.n / tw, 1), read_samples_s=round(args.n / tr, 1)))
            print(json.dumps(results[-1]), file=sys.stderr, flush=True)
    print(json.dumps({"bench": "codecs", "samples": args.n, "size": list(labels[0].shape), "results": results,
                      "machine": machine()}, indent=1))


if __name__ == "__main__":
    main()
