"""Shard codec choice on real teacher output (an HDF5 codec comparison run on opencv labels).

Labels: the opencv teacher on the real KITTI pairs of tests/data/kitti_samples/A (1242×375), repeated to
``--n`` samples. For each layout + filter chain, through distill.labels.shard: bytes per sample (all arrays, and
only d1/d2/flow with their masks, which is what KITTI PNGs hold), ms to write a sample, median ms to read one
sample at random (everything; only the three maps and masks). The shard_version 1 layout (no predictor,
bool masks) is measured in the same run so the ratios are fair. Prints JSON with machine().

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
from distill.labels.codec import Filters  # noqa: E402
from distill.labels.kitti_png import read_image  # noqa: E402
from distill.labels.shard import ShardEntry, open_shard, read_labels, write_shard  # noqa: E402
from distill.machine import machine  # noqa: E402
from distill.teachers.opencv import OpenCVTeacher  # noqa: E402

V1 = {"predictor": "none", "pack_masks": False}  # the shard_version 1 layout: plain uint16 maps, one bool per mask
SIDE = {"side_compressor": "zstd", "side_level": 3}  # confidences/extras on zstd-3, read only when asked for
CHAINS = [Filters("none", 0, False, **V1), Filters("gzip", 4, **V1), Filters("zstd", 3, **V1),
          Filters("blosc2-lz4", 5, **V1),
          Filters("zstd", 3, predictor="none"), Filters("none", 0, False), Filters("zstd", 3), Filters("zstd", 9),
          Filters("zstd", 19), Filters("zstd", 3, predictor="grad-zigzag"), Filters("blosc2-zstd", 3),
          Filters("blosc2-lz4", 9, **SIDE), Filters("blosc2-lz4hc", 5, **SIDE), Filters("blosc2-lz4hc", 9, **SIDE)]
LIKE_PNG = ("d1", "d2", "flow")  # what KITTI PNGs hold: the three maps and their validity


def teacher_labels(root: Path) -> list:
    img = root / "training"
    teacher = OpenCVTeacher()
    out = []
    for seq in ("000002", "000003"):
        ims = [read_image(img / f"image_{c}" / f"{seq}_{t}.png")[None] for t, c in
               (("10", 2), ("10", 3), ("11", 2), ("11", 3))]
        out += teacher.predict(*ims)
    return out


def _read_times(files: list, index: np.ndarray, kw: dict) -> list[float]:
    """Seconds to read sample index[j] of files[j] with read_labels(**kw), for every j."""
    out = []
    for f, i in zip(files, index, strict=True):
        t0 = time.perf_counter()
        read_labels(f, int(i), **kw)
        out.append(time.perf_counter() - t0)
    return out


def _map_bytes(f, n: int) -> int:
    """Stored bytes per sample of d1/d2/flow and their masks (the part KITTI PNGs also hold)."""
    total = 0
    for k in range(n):
        for name, ds in f[f"s/{k}"].items():
            if name.removeprefix("valid_") in LIKE_PNG:
                total += ds.id.get_storage_size()
    return total // n


def write_pngs(labels: list, tmp: Path) -> list[Path]:
    """d1, d2, flow of each sample as KITTI PNGs in tmp/png<k>/."""
    from distill.labels.kitti_png import write_disp_png, write_flow_png

    out = []
    for k, lab in enumerate(labels):
        d = tmp / f"png{k}"
        d.mkdir()
        write_disp_png(d / "d1.png", lab.d1, lab.valid["d1"])
        write_disp_png(d / "d2.png", lab.d2, lab.valid["d2"])
        write_flow_png(d / "flow.png", lab.flow, lab.valid["flow"])
        out.append(d)
    return out


def _read_png(d: Path) -> float:
    """Seconds to decode one sample's KITTI PNGs to float32 values + masks (distill.labels.kitti_png)."""
    from distill.labels.kitti_png import read_disp_png, read_flow_png

    t0 = time.perf_counter()
    read_disp_png(d / "d1.png"), read_disp_png(d / "d2.png"), read_flow_png(d / "flow.png")
    return time.perf_counter() - t0


def png_bytes(labels: list) -> tuple[int, int]:
    """Mean bytes per sample as PNGs (OpenCV's default zlib level): (d1, d2, flow as KITTI PNGs; that plus each
    confidence as an 8-bit gray PNG of the same uint8 quantisation the shard uses)."""
    from distill.labels.codec import U8_PROB, quantize
    from distill.labels.kitti_png import write_disp_png, write_flow_png, write_obj_map

    maps, total = [], []
    with tempfile.TemporaryDirectory() as tmp:
        for lab in labels:
            paths = [Path(tmp) / f"{c}.png" for c in LIKE_PNG]
            write_disp_png(paths[0], lab.d1, lab.valid["d1"])
            write_disp_png(paths[1], lab.d2, lab.valid["d2"])
            write_flow_png(paths[2], lab.flow, lab.valid["flow"])
            maps.append(sum(p.stat().st_size for p in paths))
            for c, conf in lab.confidence.items():
                paths.append(Path(tmp) / f"conf_{c}.png")
                write_obj_map(paths[-1], quantize(conf, U8_PROB)[0])  # an 8-bit gray PNG writer
            total.append(sum(p.stat().st_size for p in paths))
    return int(np.mean(maps)), int(np.mean(total))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=12)
    ap.add_argument("--reads", type=int, default=25, help="read rounds over all chains")
    ap.add_argument("--root", default=str(Path(__file__).resolve().parents[1] / "tests/data/kitti_samples/A"))
    args = ap.parse_args()
    base = teacher_labels(Path(args.root))
    labels = [base[i % len(base)] for i in range(args.n)]
    rng = np.random.default_rng(0)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        files = []
        for chain in CHAINS:
            path = Path(tmp) / f"{chain.name}.h5"
            t0 = time.perf_counter()
            info = write_shard(path, [ShardEntry(f"s{i}", lab) for i, lab in enumerate(labels)], chain)
            tw = time.perf_counter() - t0
            files.append(open_shard(path))
            results.append(dict(codec=chain.name, bytes_per_sample=info.bytes // args.n,
                                map_bytes_per_sample=_map_bytes(files[-1], args.n),
                                write_ms=round(1000 * tw / args.n, 1)))
            print(json.dumps(results[-1]), file=sys.stderr, flush=True)
        # Reads interleaved over the chains (round-robin, one random sample each): the machine is shared, so
        # load changes over time; interleaving spreads it evenly and makes the read ratios fair.
        pngs = write_pngs(base, Path(tmp))
        png_ms = []
        for name, kw in (("read_ms_all", {}), ("read_ms_maps", {"components": LIKE_PNG, "confidence": False})):
            times = []
            for _ in range(args.reads):
                times.append(_read_times(files, rng.integers(0, args.n, len(files)), kw))
                png_ms.append(_read_png(pngs[int(rng.integers(len(pngs)))]))
            for j, r in enumerate(results):
                r[name] = round(1000 * float(np.median([t[j] for t in times])), 2)
        png_read_ms = round(1000 * float(np.median(png_ms)), 2)
        for r in results:
            r["read_speedup_maps_vs_png"] = round(png_read_ms / r["read_ms_maps"], 2)
        for f in files:
            f.close()
    png_maps, png_all = png_bytes(base)
    for r in results:
        r["maps_over_png"] = round(r["map_bytes_per_sample"] / png_maps, 3)
        r["all_over_png_with_conf"] = round(r["bytes_per_sample"] / png_all, 3)
    print(json.dumps({"bench": "codecs", "samples": args.n, "size": list(labels[0].shape),
                      "png_maps_bytes_per_sample": png_maps, "png_all_bytes_per_sample": png_all,
                      "png_read_ms": png_read_ms,
                      "results": results,
                      "machine": machine()}, indent=1))


if __name__ == "__main__":
    main()
