"""The student's fp32 forward with the 1D correlation (or, --all-layers, every correlation) on each
implementation, interleaved (same weights).

    .venv/bin/python benchmarks/corr_impls/bench_corr_in_model.py [--variant full] [--size 384x1280] [--reps 4]
                                                      [--impls band,shift] [--nchw] [--all-layers]

Why: bench_corr.py times the layers on NCHW tensors, the model runs on channels_last features, and which 1D
implementation is faster differs between the two. Prints one JSON object with distill.machine.machine().
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from benchmarks.corr_impls import IMPLS  # noqa: E402
from distill.machine import machine  # noqa: E402
from distill.student import build_student  # noqa: E402
from distill.student.corr import forced_impl  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", default="full")
    ap.add_argument("--size", default="384x1280", help="H x W")
    ap.add_argument("--reps", type=int, default=4)
    ap.add_argument("--impls", default="band,shift")
    ap.add_argument("--nchw", action="store_true", help="NCHW model and inputs instead of channels_last")
    ap.add_argument("--all-layers", action="store_true", help="force the 2D and 3D layers too (default: 1D only)")
    args = ap.parse_args()
    h, w = (int(v) for v in args.size.lower().split("x"))
    fmt = torch.contiguous_format if args.nchw else torch.channels_last
    model = build_student(args.variant).eval().to(memory_format=fmt)
    g = torch.Generator().manual_seed(0)
    imgs = [torch.rand(1, 3, h, w, generator=g).contiguous(memory_format=fmt) for _ in range(4)]
    impls = args.impls.split(",")
    times: dict[str, list[float]] = {i: [] for i in impls}
    with torch.inference_mode():
        for rep in range(args.reps + 1):  # the first round is the warm-up
            for impl in impls:
                t = time.perf_counter()
                _one(model, imgs, impl, args.all_layers)
                if rep:
                    times[impl].append(time.perf_counter() - t)
    print(json.dumps({"benchmark": "corr_in_model", "variant": args.variant, "size": [h, w],
                      "layout": "nchw" if args.nchw else "channels_last",
                      "layers": "all" if args.all_layers else "1d",
                      "fp32_forward_s_min": {i: round(min(t), 4) for i, t in times.items()},
                      "fp32_forward_s": {i: [round(x, 4) for x in t] for i, t in times.items()},
                      "machine": machine()}, indent=1))


def _one(model, imgs, impl: str, all_layers: bool = False) -> None:
    """Forward with the model's 1D layers (all_layers: every correlation) forced to ``impl``, others on their
    defaults (distill.student.corr.forced_impl: a layer is 1D when its vertical radius is 0)."""
    with forced_impl(IMPLS[impl], all_layers):
        model(*imgs)


if __name__ == "__main__":
    main()
