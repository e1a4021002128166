"""Where a CPU training step's time goes: torch.profiler over the trainer's step, with the convs' FLOP rate
against this core's matmul rate (how much of the step any non-conv change could still remove).

    .venv/bin/python benchmarks/profile_train.py [--variants tiny,baseline] [--shapes 320x128x2,256x64x4]
        [--threads 1] [--steps 3]

The step is benchmarks/bench_train.training_step (forward, KITTI loss + weight decay, backward, Adam) on a fixed
random batch; ``--shapes`` are WxHxBATCH (the cpu preset's whole frames and the crop presets' crops). Per run:
seconds per step (outside the profiler), the ops with the most self time, the share of the convolutions
(forward and backward), their forward FLOPs (the profiler's count) and rate, and the backward rate taking its
FLOPs as twice the forward's (the input and weight gradients). ``matmul_gflops`` is a square fp32 matmul on the
same threads: the rate a conv can at best reach. ``conv_bound_speedup`` = step / conv time: what removing every
other op would give. Prints one JSON object with the machine (distill.machine).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
from torch.profiler import ProfilerActivity, profile

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.bench_train import training_step  # noqa: E402
from distill.machine import machine  # noqa: E402

CONV_FWD = ("aten::mkldnn_convolution", "aten::slow_conv2d_forward", "aten::slow_conv_transpose2d")
CONV_BWD = ("aten::convolution_backward",)


def matmul_gflops(n: int = 1024, reps: int = 10) -> float:
    a, b = torch.rand(n, n), torch.rand(n, n)
    a @ b
    t = time.perf_counter()
    for _ in range(reps):
        a @ b
    return 2 * n**3 * reps / (time.perf_counter() - t) / 1e9


def profile_step(variant: str, w: int, h: int, batch: int, steps: int) -> dict:
    step, params = training_step(variant, w, h, batch)
    step(), step()  # warm-up: oneDNN primitives, allocator
    t = time.perf_counter()
    for _ in range(steps):
        step()
    per_step = (time.perf_counter() - t) / steps
    with profile(activities=[ProfilerActivity.CPU], with_flops=True) as prof:
        for _ in range(steps):
            step()
    ops = prof.key_averages()
    total = sum(k.self_cpu_time_total for k in ops) / steps / 1e6  # s per step under the profiler
    fwd = sum(k.self_cpu_time_total for k in ops if k.key in CONV_FWD) / steps / 1e6
    bwd = sum(k.self_cpu_time_total for k in ops if k.key in CONV_BWD) / steps / 1e6
    flops = sum(k.flops for k in ops if k.key in ("aten::conv2d", "aten::conv_transpose2d")) / steps
    top = sorted(ops, key=lambda k: -k.self_cpu_time_total)[:12]
    return {
        "variant": variant, "size": [w, h], "batch": batch, "params": params, "s_per_step": round(per_step, 4),
        "profiled_s_per_step": round(total, 4),
        "top_ops": [{"op": k.key, "share": round(k.self_cpu_time_total / steps / 1e6 / total, 4),
                     "calls_per_step": k.count // steps} for k in top],
        "conv": {"forward_s": round(fwd, 4), "backward_s": round(bwd, 4), "share": round((fwd + bwd) / total, 4),
                 "forward_gflop": round(flops / 1e9, 3),
                 "forward_gflops": round(flops / fwd / 1e9, 1) if fwd else None,
                 "backward_gflops": round(2 * flops / bwd / 1e9, 1) if bwd else None},
        "conv_bound_speedup": round(total / (fwd + bwd), 3) if fwd + bwd else None,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default="tiny,baseline")
    ap.add_argument("--shapes", default="320x128x2,256x64x4", help="WxHxBATCH, comma-separated")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--steps", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    shapes = [tuple(int(v) for v in s.split("x")) for s in args.shapes.split(",")]
    runs = [profile_step(v, w, h, b, args.steps) for v in args.variants.split(",") for w, h, b in shapes]
    print(json.dumps({"machine": machine(), "torch": torch.__version__, "threads": args.threads,
                      "matmul_gflops": round(matmul_gflops(), 1), "runs": runs}, indent=1))


if __name__ == "__main__":
    main()
