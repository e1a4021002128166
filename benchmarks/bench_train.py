"""Seconds per DWARF training step (forward, KITTI loss + weight decay, backward, Adam) per variant.

    .venv/bin/python benchmarks/bench_train.py [--variants full,dense-3dcorr,dense,baseline,tiny] [--size 896x320]
        [--batch 4] [--steps 2] [--warmup 1] [--threads N] [--device cpu|cuda]

Inputs are random images and targets at the crop size (the loader is measured by bench_loader.py); the step is
exactly distill.training.loop's: distill.training.losses.total_loss on the model's pyramid, Adam (0.9, 0.999, 1e-8).
Prints one JSON object with distill.machine.machine().
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from distill.machine import machine  # noqa: E402
from distill.student import build_student  # noqa: E402
from distill.training.loop import forward_loss  # noqa: E402
from distill.training.losses import LossConfig  # noqa: E402

VARIANTS = ("full", "dense-3dcorr", "dense", "baseline", "tiny")


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def training_step(variant: str, w: int, h: int, batch: int, device: str = "cpu", backend: str = "fused",
                  compile_model: bool = False, precision: str = "fp32", ddp: bool = False):
    """One seeded student, Adam and a fixed random batch; returns (step(), params): step() runs the trainer's
    step once (distill.training.loop.forward_loss in ``precision``, backward, Adam) and returns nothing. ``ddp``:
    the model wrapped in DistributedDataParallel of the process group already joined (the trainer's torchrun
    path)."""
    torch.manual_seed(0)
    model = build_student(variant).to(device).train()
    model.backend = backend
    optim = torch.optim.Adam(model.parameters(), lr=3e-5, betas=(0.9, 0.999), eps=1e-8)
    net = torch.compile(model) if compile_model else model
    if ddp:
        net = torch.nn.parallel.DistributedDataParallel(net)
    g = torch.Generator().manual_seed(0)
    b = {k: torch.rand(batch, 3, h, w, generator=g).to(device) for k in ("l1", "r1", "l2", "r2")}
    b["d1"] = (torch.rand(batch, 1, h, w, generator=g) * 60 + 1).to(device)
    b["d2"] = b["d1"] * 0.95
    b["flow"] = (torch.randn(batch, 2, h, w, generator=g) * 10).to(device)
    valid = (torch.rand(batch, 1, h, w, generator=g) > 0.5).to(device)
    b.update(valid_d1=valid, valid_d2=valid, valid_flow=valid)
    cfg = LossConfig("kitti")

    def step() -> None:
        loss, _, _ = forward_loss(net, model, b, cfg, precision)
        optim.zero_grad(set_to_none=True)
        loss.backward()
        optim.step()
        _sync(device)

    return step, sum(p.numel() for p in model.parameters())


def step_seconds(variant: str, w: int, h: int, batch: int, steps: int, warmup: int, device: str) -> dict:
    step, params = training_step(variant, w, h, batch, device)
    times = []
    for i in range(warmup + steps):
        _sync(device)
        t0 = time.perf_counter()
        step()
        if i >= warmup:
            times.append(time.perf_counter() - t0)
    return {"variant": variant, "params": params,
            "seconds_per_step": [round(t, 3) for t in times], "min_s": round(min(times), 3),
            "samples_per_s": round(batch / min(times), 3)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--size", default="896x320", help="W x H, multiples of 64")
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--steps", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--device", default="cpu")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    w, h = (int(v) for v in args.size.lower().split("x"))
    runs = []
    for v in args.variants.split(","):
        runs.append(step_seconds(v, w, h, args.batch, args.steps, args.warmup, args.device))
        # on stderr as it comes: a run stopped at its time limit (device_check.sh) keeps the variants it finished
        print(json.dumps(runs[-1]), file=sys.stderr, flush=True)
    print(json.dumps({"benchmark": "train_step", "size": [w, h], "batch": args.batch, "device": args.device,
                      "runs": runs, "machine": machine()}, indent=1))


if __name__ == "__main__":
    main()
