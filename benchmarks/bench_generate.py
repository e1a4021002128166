"""End-to-end generate vs teacher-only time, bytes vs KITTI PNGs, random-access read vs PNG decode.

Input: a multiview tree at 1242×375 built from the real KITTI pairs of shared/kitti_samples/A
(frames 00, 01, 02, ... cycle the 10/11 images), labelled by the opencv teacher. Prints JSON with machine().

    .venv/bin/python benchmarks/bench_generate.py [--seqs 2 --frames 4] [--storage-only]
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
from manifests.manifest import inside  # noqa: E402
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


def png_compare(store: LabelStore, tmp: Path, rounds: int = 5) -> dict:
    """Bytes and random-access read time of the shard against the same labels as KITTI PNGs.

    Reads alternate shard / PNG sample by sample (the machine is shared: interleaving spreads load changes
    over both). "maps" = d1, d2, flow with their validity, all that KITTI PNGs hold; "all" adds the
    confidences (and as PNGs: each as an 8-bit gray PNG of the same uint8 quantisation).
    """
    from manifests.codec import U8_PROB, quantize
    from manifests.kitti_png import write_obj_map

    ids = store.ids()
    png_maps, png_all, png_dirs = [], [], []
    for k, sid in enumerate(ids):
        lab = store.read(sid)
        d = tmp / f"png{k}"
        d.mkdir()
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
    from manifests.shard import open_shard

    total = 0
    for sid in ids:
        row = store.row(sid)
        with open_shard(inside(store.root, row["shard"])) as f:
            for name, ds in f[f"s/{row['shard_index']}"].items():
                total += ds.id.get_storage_size() if name.removeprefix("valid_") in ("d1", "d2", "flow") else 0
    return total / len(ids)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seqs", type=int, default=2)
    ap.add_argument("--frames", type=int, default=4)
    ap.add_argument("--storage-only", action="store_true", help="skip the 1/2-worker timing runs (one in-process run)")
    args = ap.parse_args()
    out: dict = {"bench": "generate", "size": [1242, 375], "machine": machine(), "runs": []}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        root = build_tree(tmp / "kitti", args.seqs, args.frames)
        for workers in ((0,) if args.storage_only else (1, 2)):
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
        store = LabelStore(tmp / f"labels{out['runs'][0]['workers']}")
        if not args.storage_only:
            out["teacher_only_s_per_sample"] = teacher_only(store)
            for r in out["runs"]:
                r["overhead_vs_teacher_only"] = r["task_s_per_sample"] / out["teacher_only_s_per_sample"] - 1
        out["storage"] = png_compare(store, tmp)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
