"""Seconds per DWARF training step, eager against torch.compile (whole model or regions), interleaved in one process.

    python benchmarks/bench_compile.py [--variant tiny] [--size 320x128] [--batch 2] [--threads 2]
        [--arms eager,model,regions] [--precisions fp32,bf16] [--rounds 6] [--warmup 2] [--out FILE]

Each (arm, precision) pair is its own seeded student and Adam on one fixed random batch; the step is
benchmarks/bench_train.py's (distill.training.loop.forward_loss, backward, Adam). Arms:
- ``eager``: no compilation.
- ``model``: ``torch.compile(model)`` (the trainer's step compiled whole). On torch < 2.14 inductor's C++ backend
  writes out of bounds in the backward of the band correlation's unfold (benchmarks/compile_repro.py), so this arm
  first applies torch 2.14.1's fix (compile_repro.patch_inductor_tile2d_atomic_add); without it the process aborts.
- ``regions``: the encoder and each fused level (estimator, upsampling, context nets) compiled in place
  (``nn.Module.compile``); the correlations, warps and loss run eager. Needs no fix.

Warm-up steps run first, arm by arm (the first compiles: its seconds are reported as ``first_step_s``); then
``rounds`` rounds each run one step of every pair in turn, so drift on a shared machine hits all arms alike.
Prints (and with --out writes) one JSON object: per pair min and median seconds, samples/s, the ratio of eager's
median to the pair's, and distill.machine.machine().
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.bench_train import fixed_batch  # noqa: E402
from benchmarks.compile_repro import patch_inductor_tile2d_atomic_add  # noqa: E402
from distill.machine import machine  # noqa: E402
from distill.student import build_student  # noqa: E402
from distill.training.loop import forward_loss, make_optimizer  # noqa: E402
from distill.training.losses import LossConfig  # noqa: E402

ARMS = ("eager", "model", "regions")


def make_step(variant: str, arm: str, precision: str, b: dict):
    """A seeded student (fused backend) and Adam compiled as ``arm``; returns step() (forward, loss, backward,
    Adam step)."""
    torch.manual_seed(0)
    model = build_student(variant).train()
    optim = make_optimizer(model, 3e-5)
    net = model
    if arm == "model":
        net = torch.compile(model)
    elif arm == "regions":
        model.encoder.compile()
        for level in model.fused_levels.values():
            level.compile()
    cfg = LossConfig("kitti")

    def step() -> None:
        loss, _, _ = forward_loss(net, model, b, cfg, precision)
        optim.zero_grad(set_to_none=True)
        loss.backward()
        optim.step()

    return step


def timed(step) -> float:
    t0 = time.perf_counter()
    step()
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", default="tiny")
    ap.add_argument("--size", default="320x128", help="W x H, multiples of 64")
    ap.add_argument("--batch", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--arms", default=",".join(ARMS))
    ap.add_argument("--precisions", default="fp32,bf16")
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--warmup", type=int, default=2)
    ap.add_argument("--out", type=Path)
    args = ap.parse_args()
    arms, precisions = args.arms.split(","), args.precisions.split(",")
    bad = [a for a in arms if a not in ARMS] + [p for p in precisions if p not in ("fp32", "bf16")]
    if bad:
        print(f"error: --arms / --precisions: unknown {bad}; arms are {ARMS}, precisions fp32, bf16", file=sys.stderr)
        return 2
    torch.set_num_threads(args.threads)
    w, h = (int(v) for v in args.size.lower().split("x"))
    patched = "model" in arms and torch.__version__ < "2.14"
    if patched:
        patch_inductor_tile2d_atomic_add()
    b = fixed_batch(w, h, args.batch)
    pairs = [(a, p) for p in precisions for a in arms]
    steps, first, times = {}, {}, {pair: [] for pair in pairs}
    for pair in pairs:
        steps[pair] = make_step(args.variant, *pair, b)
        first[pair] = timed(steps[pair])
        for _ in range(args.warmup - 1):
            steps[pair]()
        print(f"{pair}: first step {first[pair]:.1f} s", file=sys.stderr, flush=True)
    for _ in range(args.rounds):
        for pair in pairs:
            times[pair].append(timed(steps[pair]))
    runs = []
    for arm, prec in pairs:
        t = times[(arm, prec)]
        eager = times.get(("eager", prec))
        runs.append({"arm": arm, "precision": prec, "first_step_s": round(first[(arm, prec)], 2),
                     "seconds_per_step": [round(v, 4) for v in t], "min_s": round(min(t), 4),
                     "median_s": round(statistics.median(t), 4),
                     "samples_per_s": round(args.batch / statistics.median(t), 3),
                     "eager_median_over_this": round(statistics.median(eager) / statistics.median(t), 3)
                     if eager else None})
    out = {"benchmark": "train_step_compile", "variant": args.variant, "size": [w, h], "batch": args.batch,
           "threads": args.threads, "rounds": args.rounds, "warmup": args.warmup,
           "inductor_fix_applied": patched, "command": "python " + " ".join(sys.argv), "runs": runs,
           "machine": machine()}
    text = json.dumps(out, indent=1)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
