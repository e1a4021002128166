"""Seconds per DWARF training step (forward, KITTI loss + weight decay, backward, Adam) per variant.

    .venv/bin/python benchmarks/bench_train.py [--variants full,dense-3dcorr,dense,baseline,tiny] [--size 896x320]
        [--batch 4] [--steps 2] [--warmup 1] [--threads N] [--device cpu|cuda] [--precision auto|fp32|bf16]
    torchrun --standalone --nproc_per_node 1 benchmarks/bench_train.py --ddp --device cuda   (nccl; gloo on cpu)

Inputs are random images and targets at the crop size (the loader is measured by bench_loader.py); the step is
exactly `distill train`'s on this machine: distill.training.loop.train_step with its optimiser
(distill.training.loop.make_optimizer) in the precision ``auto`` resolves to here (distill.machine.train_precision).
Per variant: seconds per step, samples per second, the FLOPs torch's flop counter counts (forward and backward)
and their rate against this machine's measured peak in that precision (benchmarks/peak.measured_peak).
Prints one JSON object with distill.machine.machine().
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.peak import counted_flops, measured_peak  # noqa: E402
from distill.machine import machine, train_precision  # noqa: E402
from distill.student import build_student  # noqa: E402
from distill.training.loop import forward_loss, make_optimizer, train_step  # noqa: E402
from distill.training.losses import LossConfig  # noqa: E402

VARIANTS = ("full", "dense-3dcorr", "dense", "baseline", "tiny")


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def fixed_batch(w: int, h: int, batch: int, device: str = "cpu") -> dict:
    """A seeded random batch as the loader gives it (float images in [0, 1], px labels, half the pixels valid)."""
    g = torch.Generator().manual_seed(0)
    b = {k: torch.rand(batch, 3, h, w, generator=g).to(device) for k in ("l1", "r1", "l2", "r2")}
    b["d1"] = (torch.rand(batch, 1, h, w, generator=g) * 60 + 1).to(device)
    b["d2"] = b["d1"] * 0.95
    b["flow"] = (torch.randn(batch, 2, h, w, generator=g) * 10).to(device)
    valid = (torch.rand(batch, 1, h, w, generator=g) > 0.5).to(device)
    b.update(valid_d1=valid, valid_d2=valid, valid_flow=valid)
    return b


def training_step(variant: str, w: int, h: int, batch: int, device: str = "cpu", backend: str = "fused",
                  compile_model: bool = False, precision: str = "auto", ddp: bool = False, adam: str = "trainer"):
    """One seeded student, its optimiser and a fixed random batch; returns (step(), params): step() runs
    distill.training.loop.train_step once in ``precision`` (``auto``: what `distill train` picks on this machine)
    and returns nothing. ``ddp``: the model wrapped in DistributedDataParallel of the process group already
    joined (the trainer's torchrun path). ``adam``: "trainer" (distill.training.loop.make_optimizer), "loop"
    (torch's per-tensor Adam) or "fused" (torch's fused kernel)."""
    precision = train_precision(precision, device)[0]
    torch.manual_seed(0)
    model = build_student(variant).to(device).train()
    model.backend = backend
    optim = (make_optimizer(model, 3e-5) if adam == "trainer" else
             torch.optim.Adam(model.parameters(), lr=3e-5, betas=(0.9, 0.999), eps=1e-8,
                              **({"fused": True} if adam == "fused" else {"foreach": False})))
    net = torch.compile(model) if compile_model else model
    if ddp:
        net = torch.nn.parallel.DistributedDataParallel(net)
    b = fixed_batch(w, h, batch, device)
    cfg = LossConfig("kitti")

    def step() -> None:
        train_step(net, model, optim, b, cfg, precision)
        _sync(device)

    return step, sum(p.numel() for p in model.parameters())


def step_flops(variant: str, w: int, h: int, batch: int, device: str = "cpu") -> dict[str, int]:
    """{"forward", "backward"} FLOPs of one training step (benchmarks/peak.counted_flops; fp32 counts, which
    are the same in bf16)."""
    torch.manual_seed(0)
    model = build_student(variant).to(device).train()
    b = fixed_batch(w, h, batch, device)
    return counted_flops(lambda: forward_loss(model, model, b, LossConfig("kitti"))[0])


def step_seconds(variant: str, w: int, h: int, batch: int, steps: int, warmup: int, device: str,
                 precision: str = "auto", peak: dict | None = None, ddp: bool = False) -> dict:
    step, params = training_step(variant, w, h, batch, device, precision=precision, ddp=ddp)
    times = []
    for i in range(warmup + steps):
        _sync(device)
        t0 = time.perf_counter()
        step()
        if i >= warmup:
            times.append(time.perf_counter() - t0)
    prec = train_precision(precision, device)[0]
    flops = step_flops(variant, w, h, batch, device)
    rate = (flops["forward"] + flops["backward"]) / min(times)
    row = {"variant": variant, "params": params, "precision": prec,
           "seconds_per_step": [round(t, 3) for t in times], "min_s": round(min(times), 3),
           "samples_per_s": round(batch / min(times), 3), "gflop_per_step": {k: round(v / 1e9, 3)
                                                                             for k, v in flops.items()},
           "achieved_gflops": round(rate / 1e9, 1)}
    if peak and prec in peak:
        row["fraction_of_peak"] = round(rate / 1e9 / peak[prec]["gflops"], 3)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variants", default=",".join(VARIANTS))
    ap.add_argument("--size", default="896x320", help="W x H, multiples of 64")
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--steps", type=int, default=2)
    ap.add_argument("--warmup", type=int, default=1)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--precision", default="auto", choices=("auto", "fp32", "bf16"))
    ap.add_argument("--ddp", action="store_true", help="under torchrun: the model in DistributedDataParallel "
                    "(nccl on cuda, gloo on cpu), as `torchrun -m distill train` runs it")
    args = ap.parse_args()
    if args.ddp:
        import torch.distributed as dist

        cuda = args.device.startswith("cuda")
        dist.init_process_group("nccl" if cuda else "gloo")
        if cuda:
            args.device = f"cuda:{int(os.environ.get('LOCAL_RANK', 0))}"
            torch.cuda.set_device(args.device)
    if args.threads:
        torch.set_num_threads(args.threads)
    w, h = (int(v) for v in args.size.lower().split("x"))
    peak = measured_peak() if args.device == "cpu" else None
    runs = []
    for v in args.variants.split(","):
        runs.append(step_seconds(v, w, h, args.batch, args.steps, args.warmup, args.device, args.precision, peak,
                                 args.ddp))
        # on stderr as it comes: a run stopped at its time limit (device_check.sh) keeps the variants it finished
        print(json.dumps(runs[-1]), file=sys.stderr, flush=True)
    print(json.dumps({"benchmark": "train_step", "size": [w, h], "batch": args.batch, "device": args.device,
                      "ddp": args.ddp, "peak": peak, "runs": runs, "machine": machine()}, indent=1))


if __name__ == "__main__":
    main()
