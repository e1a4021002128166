"""End-to-end generate vs teacher-only time, bytes vs KITTI PNGs, random-access read vs PNG decode.

Input: a multiview tree at 1242×375 built from the real KITTI pairs of tests/data/kitti_samples/A
(frames 00, 01, 02, ... cycle the 10/11 images), labelled by the opencv teacher. Prints JSON with machine().

    .venv/bin/python benchmarks/bench_generate.py [--seqs 4 --frames 16 --rounds 3] [--storage-only]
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
from distill.generate import GenerateConfig, generate  # noqa: E402
from distill.labels.kitti_png import read_disp_png, read_flow_png, read_image, write_disp_png, write_flow_png  # noqa: E402
from distill.labels.manifest import inside  # noqa: E402
from distill.labels.shard import IMAGE_KEYS  # noqa: E402
from distill.labels.store import LabelStore  # noqa: E402
from distill.machine import machine  # noqa: E402
from distill.teachers.opencv import OpenCVTeacher  # noqa: E402

KITTI_A = Path(__file__).resolve().parents[1] / "tests" / "data" / "kitti_samples" / "A"


def build_tree(root: Path, seqs: int, frames: int) -> Path:
    d = root / "data_scene_flow_multiview" / "training"
    for cam in ("image_2", "image_3"):
        (d / cam).mkdir(parents=True)
        for s in range(seqs):
            src = ("000002", "000003")[s % 2]
            for t in range(frames):
                shutil.copy(KITTI_A / "training" / cam / f"{src}_{10 + t % 2}.png", d / cam / f"{s:06d}_{t:02d}.png")
    return root


def _teacher_times(paths: list[list[str]], threads: int) -> list[float]:
    """Seconds of OpenCVTeacher.predict per sample (images decoded before the clock starts)."""
    import cv2

    cv2.setNumThreads(threads)
    teacher, times = OpenCVTeacher(), []
    for quad in paths:
        ims = [read_image(p)[None] for p in quad]
        t0 = time.perf_counter()
        teacher.predict(*ims)
        times.append(time.perf_counter() - t0)
    return times


def teacher_only(store: LabelStore, procs: int) -> float:
    """Seconds per sample of the bare teacher over the run's samples, split across ``procs`` processes.

    One process uses every core (OpenCV's default); ``procs`` > 1 gives each process its share, as the
    generate engine does. The figure is the slowest process's sum over all samples: the wall time a
    perfectly balanced bare-teacher run would take.
    """
    import multiprocessing as mp

    paths = [[str(store.row(sid)[k]) for k in IMAGE_KEYS] for sid in store.ids()]
    threads = max(1, (mp.cpu_count() or 1) // procs)
    # Fresh processes for 1 and 2 alike (this one has run clusters and holds the tree's arrays).
    with mp.get_context("spawn").Pool(procs) as pool:
        sums = pool.starmap(_teacher_times, [(paths[i::procs], threads) for i in range(procs)])
    return max(float(np.sum(t)) for t in sums) / len(paths)


def png_compare(store: LabelStore, tmp: Path, rounds: int = 5) -> dict:
    """Bytes and random-access read time of the shard against the same labels as KITTI PNGs.

    Reads alternate shard / PNG sample by sample (the machine is shared: interleaving spreads load changes
    over both). "maps" = d1, d2, flow with their validity, all that KITTI PNGs hold; "all" adds the
    confidences (and as PNGs: each as an 8-bit gray PNG of the same uint8 quantisation).
    """
    from distill.labels.codec import U8_PROB, quantize
    from distill.labels.kitti_png import write_obj_map

    ids = store.ids()
    png_maps, png_all, png_dirs = [], [], []
    for k, sid in enumerate(ids):
        lab = store.read(sid)
        d = tmp / f"png{k}"
        d.mkdir(parents=True)
        write_disp_png(d / "d1.png", lab.d1, lab.valid["d1"])
        write_disp_png(d / "d2.png", lab.d2, lab.valid["d2"])
        write_flow_png(d / "flow.png", lab.flow, lab.valid["flow"])
        png_maps.append(sum((d / f"{c}.png").stat().st_size for c in ("d1", "d2", "flow")))
        for c, conf in lab.confidence.items():
            write_obj_map(d / f"conf_{c}.png", quantize(conf, U8_PROB)[0])
        png_all.append(sum(p.stat().st_size for p in d.glob("*.png")))
        png_dirs.append(d)
    rng = np.random.default_rng(0)
    t_png, t_maps, t_all = [], [], []
    maps = ("d1", "d2", "flow")
    for i in (int(i) for _ in range(rounds) for i in rng.permutation(len(ids))):
        d = png_dirs[i]
        t0 = time.perf_counter()
        read_disp_png(d / "d1.png"), read_disp_png(d / "d2.png"), read_flow_png(d / "flow.png")
        t_png.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        store.read(ids[i], components=maps, confidence=False)
        t_maps.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        store.read(ids[i])
        t_all.append(time.perf_counter() - t0)
    shard_bytes = sum(store.shards().column("bytes").to_pylist()) / len(ids)
    ms = {k: 1000 * float(np.median(v)) for k, v in (("png", t_png), ("maps", t_maps), ("all", t_all))}
    return {"shard_bytes_per_sample": shard_bytes, "shard_map_bytes_per_sample": _map_bytes(store, ids),
            "png_bytes_per_sample": float(np.mean(png_maps)), "png_with_conf_bytes_per_sample": float(np.mean(png_all)),
            "read_ms_png": ms["png"], "read_ms_shard_maps": ms["maps"], "read_ms_shard_all": ms["all"],
            "read_speedup_maps": ms["png"] / ms["maps"], "read_speedup_all": ms["png"] / ms["all"],
            "bytes_ratio_maps_over_png": _map_bytes(store, ids) / float(np.mean(png_maps)),
            "bytes_ratio_all_over_png_with_conf": shard_bytes / float(np.mean(png_all)), "reads": len(t_png)}


def _map_bytes(store: LabelStore, ids: list[str]) -> float:
    """Stored bytes per sample of d1/d2/flow and their masks (what the KITTI PNGs hold)."""
    from distill.labels.shard import open_shard

    total = 0
    for sid in ids:
        row = store.row(sid)
        with open_shard(inside(store.root, row["shard"])) as f:
            for name, ds in f[f"s/{row['shard_index']}"].items():
                total += ds.id.get_storage_size() if name.removeprefix("valid_") in ("d1", "d2", "flow") else 0
    return total / len(ids)


def _generate_run(root: Path, labels: Path, workers: int, shard_size: int) -> dict:
    """One fresh ``distill generate`` into ``labels``: wall and in-task times per sample."""
    if labels.exists():
        shutil.rmtree(labels)
    cfg = GenerateConfig(root=root, split="multiview", teacher="opencv", out=labels, workers=workers,
                         shard_size=shard_size)
    t0 = time.perf_counter()
    res = generate(cfg, quiet=True)
    wall = time.perf_counter() - t0
    rows = LabelStore(labels).table().to_pylist()
    t_teacher = float(np.mean([r["seconds_teacher"] for r in rows]))
    t_total = float(np.mean([r["seconds_total"] for r in rows]))
    return {"workers": workers, "samples": res.done, "wall_s": wall, "wall_s_per_sample": wall / res.done,
            "task_s_per_sample": t_total, "teacher_s_per_sample_in_task": t_teacher,
            "task_overhead": t_total / t_teacher - 1}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seqs", type=int, default=4)
    ap.add_argument("--frames", type=int, default=16)
    ap.add_argument("--rounds", type=int, default=3, help="alternating generate / bare-teacher rounds per worker count")
    ap.add_argument("--storage-only", action="store_true", help="skip the 1/2-worker timing runs (one in-process run)")
    args = ap.parse_args()
    out: dict = {"bench": "generate", "size": [1242, 375], "machine": machine(), "runs": [], "overhead": {}}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        root = build_tree(tmp / "kitti", args.seqs, args.frames)
        labels = tmp / "labels"
        if args.storage_only:
            _generate_run(root, labels, 0, args.frames - 1)
        # Overhead = end-to-end wall per sample (cluster start, image reads, shard writes, manifest commits)
        # over the bare teacher in as many fresh processes. This VM's speed drifts by ±10 % over minutes, so
        # each round runs the two back to back and the figure is the median of the rounds' ratios.
        for workers in () if args.storage_only else (1, 2):
            for k in range(args.rounds):
                r = _generate_run(root, labels, workers, args.frames - 1)
                r["round"] = k
                r["teacher_only_s_per_sample"] = teacher_only(LabelStore(labels), workers)
                r["overhead_vs_teacher_only"] = r["wall_s_per_sample"] / r["teacher_only_s_per_sample"] - 1
                out["runs"].append(r)
                print(json.dumps(r), file=sys.stderr, flush=True)
            ratios = [r["overhead_vs_teacher_only"] for r in out["runs"] if r["workers"] == workers]
            out["overhead"][f"workers_{workers}"] = {"median": float(np.median(ratios)), "rounds": ratios}
        out["storage"] = png_compare(LabelStore(labels), tmp)
        # The same comparison with freed memory kept in the heap (distill.labels.memory), as the training loader's
        # workers run: both readers then reuse their arrays' pages instead of faulting them in on every read.
        from distill.labels.memory import keep_freed_memory

        if keep_freed_memory():
            out["storage_kept_heap"] = png_compare(LabelStore(labels), tmp / "kept")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
