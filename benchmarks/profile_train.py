"""Where a training step's time goes, op by op, forward and backward, against this machine's measured peak.

    .venv/bin/python benchmarks/profile_train.py [--variants tiny,baseline] [--shape 320x128x2]
        [--precisions fp32,bf16] [--threads 0] [--steps 3] [--top 14]

The step is benchmarks/bench_train.training_step (distill.training.loop.train_step: forward, KITTI loss + weight
decay, backward, Adam) on a fixed random batch; ``--shape`` is WxHxBATCH (default: the cpu recipe's crop and
batch). Two torch.profiler passes per (variant, precision): the forward and loss alone, and the whole step; an
op's backward-and-optimiser time is the step's self time minus the forward's. Per op: milliseconds per step
forward and backward, share of the profiled step, and where torch's flop counter counts its FLOPs (convolutions,
matmuls) the achieved rate and its fraction of the measured peak in that precision (benchmarks/peak). Also the
step's seconds outside the profiler and its overall rate. Prints one JSON object with the machine.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from collections import defaultdict
from pathlib import Path

import torch
from torch.profiler import ProfilerActivity, profile
from torch.utils.flop_counter import FlopCounterMode

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.bench_train import fixed_batch, training_step  # noqa: E402
from benchmarks.peak import measured_peak  # noqa: E402
from distill.machine import machine  # noqa: E402
from distill.student import build_student  # noqa: E402
from distill.training.loop import forward_loss  # noqa: E402
from distill.training.losses import LossConfig  # noqa: E402

# profiler op -> the flop counter's op whose FLOPs it executes (forward and backward passes apart)
FLOP_OPS = {"aten::mkldnn_convolution": ("convolution", "forward"),
            "aten::convolution_backward": ("convolution_backward", "backward"),
            "aten::bmm": ("bmm", None), "aten::mm": ("mm", None), "aten::addmm": ("addmm", None)}


def _self_ms(prof, steps: int) -> dict[str, float]:
    out: dict[str, float] = defaultdict(float)
    for k in prof.key_averages():
        out[k.key] += k.self_cpu_time_total / steps / 1e3
    return out


def _flops_by_op(variant: str, w: int, h: int, batch: int) -> dict[str, dict[str, int]]:
    """{"forward"|"backward": {op name: FLOPs}} of one step, torch.utils.flop_counter's count."""
    torch.manual_seed(0)
    model = build_student(variant).train()
    b = fixed_batch(w, h, batch)
    res = {}
    with FlopCounterMode(display=False) as fc:
        loss = forward_loss(model, model, b, LossConfig("kitti"))[0]
    res["forward"] = {str(op).split(".")[-1]: n for op, n in fc.get_flop_counts()["Global"].items()}
    with FlopCounterMode(display=False) as fc:
        loss.backward()
    res["backward"] = {str(op).split(".")[-1]: n for op, n in fc.get_flop_counts()["Global"].items()}
    return res


def profile_step(variant: str, w: int, h: int, batch: int, precision: str, steps: int, top: int,
                 peak: dict) -> dict:
    step, params = training_step(variant, w, h, batch, precision=precision)
    step(), step()  # warm-up: oneDNN primitives, the allocator's pool
    t = time.perf_counter()
    for _ in range(steps):
        step()
    per_step = (time.perf_counter() - t) / steps
    torch.manual_seed(0)
    model = build_student(variant).train()
    b, cfg = fixed_batch(w, h, batch), LossConfig("kitti")
    forward_loss(model, model, b, cfg, precision)  # warm-up
    with profile(activities=[ProfilerActivity.CPU]) as fprof:
        for _ in range(steps):
            forward_loss(model, model, b, cfg, precision)
    with profile(activities=[ProfilerActivity.CPU]) as sprof:
        for _ in range(steps):
            step()
    fwd, whole = _self_ms(fprof, steps), _self_ms(sprof, steps)
    total = sum(whole.values())
    flops = _flops_by_op(variant, w, h, batch)
    all_flops = sum(sum(d.values()) for d in flops.values())
    rows = []
    for op in sorted(whole, key=lambda k: -whole[k])[:top]:
        f_ms = min(fwd.get(op, 0.0), whole[op])
        row = {"op": op, "forward_ms": round(f_ms, 2), "backward_ms": round(whole[op] - f_ms, 2),
               "share": round(whole[op] / total, 4)}
        if op in FLOP_OPS:
            name, phase = FLOP_OPS[op]
            n = sum(flops[p].get(name, 0) for p in ("forward", "backward") if phase in (None, p))
            if n:
                row["gflop"] = round(n / 1e9, 3)
                row["gflops"] = round(n / whole[op] * 1e3 / 1e9, 1)
                row["fraction_of_peak"] = round(row["gflops"] / peak[precision]["gflops"], 3)
        rows.append(row)
    return {"variant": variant, "size": [w, h], "batch": batch, "precision": precision, "params": params,
            "s_per_step": round(per_step, 4), "profiled_ms_per_step": round(total, 1),
            "gflop_per_step": round(all_flops / 1e9, 3), "achieved_gflops": round(all_flops / per_step / 1e9, 1),
            "fraction_of_peak": round(all_flops / per_step / 1e9 / peak[precision]["gflops"], 3), "ops": rows}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default="tiny,baseline")
    ap.add_argument("--shape", default="320x128x2", help="WxHxBATCH")
    ap.add_argument("--precisions", default="fp32,bf16")
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default, all cores)")
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--top", type=int, default=14)
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    w, h, b = (int(v) for v in args.shape.split("x"))
    peak = measured_peak()
    runs = []
    for v in args.variants.split(","):
        for p in args.precisions.split(","):
            runs.append(profile_step(v, w, h, b, p, args.steps, args.top, peak))
            print(json.dumps({k: runs[-1][k] for k in ("variant", "precision", "s_per_step", "fraction_of_peak")}),
                  file=sys.stderr, flush=True)
    print(json.dumps({"benchmark": "train_profile", "threads": torch.get_num_threads(), "peak": peak, "runs": runs,
                      "machine": machine()}, indent=1))


if __name__ == "__main__":
    main()
