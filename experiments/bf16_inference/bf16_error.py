"""How far bf16 autocast moves a student's predictions from fp32, with the encoder in bf16 and in fp32.

    .venv/bin/python experiments/bf16_inference/bf16_error.py [--students tiny-synthetic] [--random tiny,full]
        [--root tests/data/kitti_samples/A] > experiments/bf16_inference/results/kitti_samples.json

For each student (a shipped name or a checkpoint; ``--random``: seeded untrained variants), each real pair of
the KITTI root's training split, each scale (``auto``: the student's trained scale; ``native``: the full frame)
and each encoder precision (``DWARF.fp32_encoder``): distill.student.inference.predict_pair in fp32 and in bf16,
and the relative error ||bf16 − fp32|| / ||fp32|| of D1, D2 and the flow; per row the largest over pairs and
outputs. Prints one JSON object with the machine.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from distill.kitti import list_samples  # noqa: E402
from distill.labels.kitti_png import read_image  # noqa: E402
from distill.machine import machine  # noqa: E402
from distill.student import build_student  # noqa: E402
from distill.student.inference import predict_pair  # noqa: E402
from distill.student.pretrained import load_student  # noqa: E402


def largest_error(model, pairs, scale: str) -> float:
    worst = 0.0
    for images in pairs:
        ref = predict_pair(model, *images, precision="fp32", scale=scale)
        out = predict_pair(model, *images, precision="bf16", scale=scale)
        for key in ("d1", "d2", "flow"):
            worst = max(worst, float(np.linalg.norm(out[key] - ref[key]) / np.linalg.norm(ref[key])))
    return worst


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--students", default="tiny-synthetic", help="comma list of shipped names or checkpoints")
    ap.add_argument("--random", default="tiny,full", help="comma list of variants at a seeded random init")
    ap.add_argument("--root", default="tests/data/kitti_samples/A")
    args = ap.parse_args()
    samples = list_samples(args.root, "training")
    pairs = [[read_image(p) for p in (s.l1, s.r1, s.l2, s.r2)] for s in samples]
    models = {name: load_student(name) for name in filter(None, args.students.split(","))}
    for v in filter(None, args.random.split(",")):
        torch.manual_seed(0)
        models[f"{v} (random init)"] = build_student(v)
    rows = {}
    for name, model in models.items():
        for scale in ("auto", "native"):
            for fp32_encoder in (False, True):
                model.fp32_encoder = fp32_encoder
                key = f"{name}, {scale}, encoder {'fp32' if fp32_encoder else 'bf16'}"
                rows[key] = {"student": name, "scale": scale, "encoder": "fp32" if fp32_encoder else "bf16",
                             "max_rel_error": round(largest_error(model, pairs, scale), 5)}
                print(key, rows[key]["max_rel_error"], file=sys.stderr, flush=True)
    print(json.dumps({"root": args.root, "pairs": [s.sample_id for s in samples], "rows": rows,
                      "torch": torch.__version__, "machine": machine()}, indent=1))


if __name__ == "__main__":
    main()
