"""Score a teacher's D1/D2/Fl/SF with the devkit metrics (distill.metrics) on KITTI-layout samples; JSON out.

Two ways of scoring each configuration:
- ``dense``: the prediction with the teacher's validity as the submission's validity, so the devkit's
  background interpolation fills every invalid pixel; scored on every GT-valid pixel ("all" columns).
- ``masked``: scored only where the teacher marks the component valid (GT validity ∧ teacher validity;
  SF: all three), with ``kept`` = the fraction of GT pixels that survive the mask.

    .venv/bin/python experiments/score_teacher/score_teacher.py --root tests/data/kitti_samples/A
    .venv/bin/python experiments/score_teacher/score_teacher.py --synth 3 --variants default,no-checks
    .venv/bin/python experiments/score_teacher/score_teacher.py --teacher netdef-sceneflow --variants default

``--variants`` picks OpenCV configurations by name (VARIANTS below; ``default`` = OpenCVConfig()); for
another teacher only ``default`` applies. Rows are pooled over images (pixel-weighted, as the devkit).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from distill.labels.kitti_png import read_disp_png, read_flow_png, read_image, read_obj_map  # noqa: E402
from distill.machine import machine  # noqa: E402
from distill.metrics import Counts, evaluate_sample  # noqa: E402
from distill.teachers.opencv import OpenCVConfig  # noqa: E402
from distill.teachers.opencv_flow import FlowConfig  # noqa: E402
from distill.teachers.opencv_stereo import StereoConfig  # noqa: E402
from distill.teachers.registry import get_teacher  # noqa: E402

_D = OpenCVConfig()
VARIANTS: dict[str, OpenCVConfig] = {
    "default": _D,
    "no-checks": replace(_D, stereo=replace(_D.stereo, lr_max_diff=0.0), flow=replace(_D.flow, fb_beta=0.0)),
    "sgbm-untuned": replace(_D, stereo=StereoConfig(block_size=5, p1_factor=8, p2_factor=32, uniqueness_ratio=10,
                                                    color=True)),  # fmt: skip
    # the untouched DIS presets (the default is MEDIUM refined to finest scale 0 with patch stride 2)
    "dis-ultrafast": replace(_D, flow=FlowConfig(preset="ultrafast", finest_scale=None, patch_stride=None)),
    "dis-fast": replace(_D, flow=FlowConfig(preset="fast", finest_scale=None, patch_stride=None)),
    "dis-medium": replace(_D, flow=FlowConfig(preset="medium", finest_scale=None, patch_stride=None)),
    "farneback": replace(_D, flow=FlowConfig(method="farneback")),
}
METRIC_KEYS = {"D1": "disp_{}_0", "D2": "disp_{}_1", "Fl": "flow_{}", "SF": "scene_flow_{}"}
PRED_OF = {"disp_0": "d1", "disp_1": "d2", "flow": "flow"}


def load_gt(gt_paths: dict[str, Path]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    gt = {}
    for name, path in gt_paths.items():
        if name.startswith("disp_"):
            gt[name] = read_disp_png(path)
        elif name.startswith("flow_"):
            gt[name] = read_flow_png(path)
    return gt


def score_sample(labels, gt, obj_map) -> tuple[dict[str, Counts], dict[str, Counts], dict[str, tuple[int, int]]]:
    """(dense counts, masked counts, kept (masked GT px, GT px) per metric) of one image."""
    pred = {k: (labels.get(c), labels.valid[c]) for k, c in PRED_OF.items()}
    dense = evaluate_sample(gt, pred, obj_map)
    comp_of_gt = {"disp_{}_0": "d1", "disp_{}_1": "d2", "flow_{}": "flow"}
    masked_gt = {}
    for pattern, comp in comp_of_gt.items():
        for kind in ("noc", "occ"):
            name = pattern.format(kind)
            if name in gt:
                masked_gt[name] = (gt[name][0], gt[name][1] & labels.valid[comp])
    masked = evaluate_sample(masked_gt, pred, obj_map)
    kept = {}
    for kind in ("noc", "occ"):
        names = [p.format(kind) for p in comp_of_gt]
        for name in names:
            if name in gt:
                kept[name] = (int(masked_gt[name][1].sum()), int(gt[name][1].sum()))
        if all(n in gt for n in names):
            sf_gt = np.logical_and.reduce([gt[n][1] for n in names])
            sf_kept = np.logical_and.reduce([masked_gt[n][1] for n in names])
            kept[f"scene_flow_{kind}"] = (int(sf_kept.sum()), int(sf_gt.sum()))
    return dense, masked, kept


def score(teacher, samples, obj_maps: bool) -> dict:
    """Pool the three tallies over ``samples`` (discovery Samples with GT); returns the JSON-ready table."""
    dense: dict[str, Counts] = {}
    masked: dict[str, Counts] = {}
    kept: dict[str, list[int]] = {}
    seconds = []
    for s in samples:
        imgs = [read_image(p)[None] for p in (s.l1, s.r1, s.l2, s.r2)]
        t0 = time.perf_counter()
        labels = teacher.predict(*imgs)[0]
        seconds.append(time.perf_counter() - t0)
        obj = read_obj_map(s.gt["obj_map"]) if obj_maps and "obj_map" in s.gt else None
        d, m, k = score_sample(labels, load_gt(dict(s.gt)), obj)
        for name, c in d.items():
            dense[name] = dense.get(name, Counts()) + c
        for name, c in m.items():
            masked[name] = masked.get(name, Counts()) + c
        for name, (a, b) in k.items():
            acc = kept.setdefault(name, [0, 0])
            acc[0] += a
            acc[1] += b
    table = {}
    for label, pattern in METRIC_KEYS.items():
        for kind, col in (("occ", "all"), ("noc", "noc")):
            name = pattern.format(kind)
            if name not in dense:
                continue
            rd, rm = dense[name].rates(), masked[name].rates()
            table[f"{label}-{col}"] = {
                "dense": round(100 * rd["all"], 2),
                "dense_bg": round(100 * rd["bg"], 2),
                "dense_fg": round(100 * rd["fg"], 2) if dense[name].px_fg else None,
                "masked": round(100 * rm["all"], 2),
                "kept": round(100 * kept[name][0] / max(kept[name][1], 1), 1),
            }
    return {"images": len(samples), "seconds_per_sample": round(float(np.mean(seconds)), 3), "table": table}


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--root", type=Path, help="a KITTI tree holding the training split (pair 10→11, GT)")
    ap.add_argument("--synth", type=int, default=0, help="also score N synthetic sequences (distill.synth)")
    ap.add_argument("--synth-size", default="1242x375", help="W×H of the synthetic images")
    ap.add_argument("--teacher", default="opencv")
    ap.add_argument("--variants", default="default,no-checks", help=f"comma list of {', '.join(VARIANTS)}")
    ap.add_argument("--threads", type=int, default=0, help="cv2 threads (0: OpenCV default)")
    args = ap.parse_args(argv)

    from distill.kitti import list_samples

    sets: dict[str, list] = {}
    tmp = None
    if args.root:
        sets[f"kitti:{args.root}"] = list_samples(args.root, "training")
    if args.synth:
        from distill.synth import SynthConfig, generate_tree

        w, h = (int(x) for x in args.synth_size.lower().split("x"))
        tmp = tempfile.TemporaryDirectory(prefix="score_teacher_")
        root = generate_tree(Path(tmp.name) / "synth", SynthConfig(sequences=args.synth, width=w, height=h))
        sets[f"synth:{args.synth}x{w}x{h}"] = list_samples(root, "training")
    if not sets:
        ap.error("give --root and/or --synth")
    out = {"benchmark": "score_teacher", "teacher": args.teacher, "machine": machine(), "results": []}
    for name in args.variants.split(","):
        if args.teacher == "opencv":
            cfg = replace(VARIANTS[name], threads=args.threads)
            teacher = get_teacher("opencv", config=cfg)
        else:
            teacher = get_teacher(args.teacher)
        for set_name, samples in sets.items():
            print(f"scoring {name} on {set_name} ({len(samples)} images)", file=sys.stderr, flush=True)
            res = score(teacher, samples, obj_maps=True)
            out["results"].append({"variant": name, "data": set_name, "config_hash": teacher.config_hash(), **res})
    print(json.dumps(out, indent=1))
    if tmp is not None:
        tmp.cleanup()


if __name__ == "__main__":
    main()
