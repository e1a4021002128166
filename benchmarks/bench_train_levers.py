"""What makes a CPU training step faster: interleaved A/B of the levers on one machine, in one run.

    .venv/bin/python benchmarks/bench_train_levers.py [--variant tiny] [--size 320x128] [--batch 2] [--rounds 5]
        [--steps 4] [--arms baseline,auto,bf16,adam_loop,adam_fused,threads1,reference,batch2x] [--no-processes]

Every arm is the trainer's step (benchmarks/bench_train.training_step: distill.training.loop.train_step) on a
fixed random batch, by default at the cpu recipe's crop and batch, each in a process of its own. Arms are timed
in rounds, each round running every arm for ``--steps`` steps in turn, so drift of a shared VM hits all arms
alike; an arm's figure is its median over rounds of the per-round mean, in seconds per *sample* (batch2x is
compared per sample).

  baseline   fp32, the fused backend (channels_last), the trainer's foreach Adam, torch's threads (all cores)
  auto       what `distill train` runs here: the precision distill.machine.train_precision picks
  bf16       bf16 autocast of the forward (the encoder in fp32; weights, Adam and the loss in fp32)
  adam_loop  torch's per-tensor Adam (the same numbers as foreach)
  adam_fused torch's fused Adam kernel (other rounding)
  threads1   the baseline on one thread
  reference  the unfused NCHW backend
  batch2x    twice the batch
  compile    torch.compile of the model (inductor; compile time reported apart): not in the default arms,
             because torch 2.13's inductor writes out of bounds in the correlation's backward and the arm's
             process aborts or computes wrong gradients (benchmarks/compile_repro.py)

bf16 on a CPU without native bf16 (distill.machine.native_bf16) runs one step per round: it is 6-10x slower.
Unless ``--no-processes``, it then measures throughput of two training processes at one thread each against one
process at all threads (the way `distill reproduce` on one --out uses two cores), and the step of one batch split
over two DistributedDataParallel ranks (gloo) at one thread each against the same batch in one process at all
threads (`torchrun --nproc_per_node 2 -m distill train` on a CPU). Prints one JSON object with the measured peak
(benchmarks/peak.measured_peak) and the machine (distill.machine: CPU model, AVX-512/AMX flags).
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks.bench_train import step_flops, training_step  # noqa: E402
from benchmarks.peak import measured_peak  # noqa: E402
from distill.machine import free_port, machine, native_bf16, train_precision  # noqa: E402

ARMS = ("baseline", "auto", "bf16", "adam_loop", "adam_fused", "threads1", "reference", "batch2x", "compile")
DEFAULT_ARMS = ARMS[:-1]


def build_arm(name: str, variant: str, w: int, h: int, batch: int) -> tuple[callable, int, int | None, float]:
    """(step, batch, threads or None for torch's default, seconds spent building: compile included)."""
    t0 = time.perf_counter()
    kw = {"precision": "fp32", **{"reference": {"backend": "reference"}, "compile": {"compile_model": True},
                                  "bf16": {"precision": "bf16"}, "auto": {"precision": "auto"},
                                  "adam_loop": {"adam": "loop"}, "adam_fused": {"adam": "fused"}}.get(name, {})}
    b = 2 * batch if name == "batch2x" else batch
    step, _ = training_step(variant, w, h, b, **kw)
    step()  # warm-up (and for compile: the compilation)
    return step, b, (1 if name == "threads1" else None), time.perf_counter() - t0


def _arm_worker(args) -> None:
    """One arm in its own process: build and warm it up, say ``ready BATCH BUILD_S``, then answer every line
    holding a step count with the seconds those steps took."""
    step, b, threads, build_s = build_arm(args.arm_worker, args.variant, *args.wh, args.batch)
    if threads:
        torch.set_num_threads(threads)
    print(f"ready {b} {build_s}", flush=True)
    for line in sys.stdin:
        n = int(line)
        t0 = time.perf_counter()
        for _ in range(n):
            step()
        print(time.perf_counter() - t0, flush=True)


def interleaved(arms: list[str], variant: str, w: int, h: int, batch: int, rounds: int, steps: int,
                peak: dict) -> dict:
    """Each arm in its own long-lived process (arms sharing one process slowed one another: its allocator and
    oneDNN caches held the other arms' shapes), asked for ``steps`` steps in turn, round after round; the idle
    ones wait on their stdin. An arm whose process dies (compile's abort) is reported with its exit code."""
    procs, out, built = {}, {}, {}
    for a in arms:
        p = subprocess.Popen([sys.executable, __file__, "--arm-worker", a, "--variant", variant, "--size",
                              f"{w}x{h}", "--batch", str(batch)], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             text=True)
        line = p.stdout.readline().split()
        if not line or line[0] != "ready":
            out[a] = {"error": f"the arm's process ended with exit {p.wait()} before its first step"}
            continue
        procs[a], built[a] = p, int(line[1])
        out[a] = {"build_s": round(float(line[2]), 2), "s_per_sample": []}
    for _ in range(rounds):
        for a, p in list(procs.items()):
            n = 1 if a == "bf16" and not native_bf16() else steps
            p.stdin.write(f"{n}\n")
            p.stdin.flush()
            answer = p.stdout.readline()
            if not answer:
                out[a] = {"error": f"the arm's process ended with exit {p.wait()} during the rounds"}
                del procs[a], built[a]
                continue
            out[a]["s_per_sample"].append(float(answer) / (n * built[a]))
    for p in procs.values():
        p.stdin.close()
        p.wait()
    base = statistics.median(out["baseline"]["s_per_sample"]) if "baseline" in built else None
    flops = {}
    for a in built:
        med = statistics.median(out[a]["s_per_sample"])
        b = built[a]
        if b not in flops:
            flops[b] = sum(step_flops(variant, w, h, b).values())
        prec = {"bf16": "bf16", "auto": train_precision("auto", "cpu")[0]}.get(a, "fp32")
        rate = flops[b] / (med * b) / 1e9
        out[a].update(median_s_per_sample=round(med, 4), s_per_step_at_batch=round(med * b, 3),
                      speedup_vs_baseline=round(base / med, 2) if base else None, precision=prec,
                      achieved_gflops=round(rate, 1), fraction_of_peak=round(rate / peak[prec]["gflops"], 3),
                      s_per_sample=[round(v, 4) for v in out[a]["s_per_sample"]])
    return out


def _worker(args) -> None:
    torch.set_num_threads(args.threads)
    if args.ddp:  # RANK, WORLD_SIZE, MASTER_ADDR and MASTER_PORT come from the parent, as torchrun sets them
        torch.distributed.init_process_group("gloo")
    step, _ = training_step(args.variant, *args.wh, args.batch, ddp=args.ddp)
    step()
    if args.ddp:
        torch.distributed.barrier()  # both ranks start the timed steps together
    t0 = time.perf_counter()
    for _ in range(args.steps):
        step()
    print(json.dumps({"seconds": time.perf_counter() - t0}))


def processes(variant: str, w: int, h: int, batch: int, steps: int) -> dict:
    """Samples per second: one process at torch's threads vs two concurrent processes at one thread each; and
    seconds per step of that one process vs one batch split over two DDP ranks at one thread each."""
    def run(n: int, threads: int, ddp: bool = False) -> float:
        """Seconds of the slowest of n concurrent processes for ``steps`` steps (ddp: one batch split over them)."""
        cmd = [sys.executable, __file__, "--worker", "--variant", variant, "--size", f"{w}x{h}",
               "--batch", str(batch // n if ddp else batch), "--steps", str(steps), "--threads", str(threads)]
        env = [dict(os.environ, RANK=str(r), WORLD_SIZE=str(n), MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
               for r in range(n)] if ddp else [None] * n
        procs = [subprocess.Popen([*cmd, *(["--ddp"] if ddp else [])], stdout=subprocess.PIPE, text=True, env=e)
                 for e in env]
        return max(json.loads(p.communicate()[0])["seconds"] for p in procs)

    port = free_port()
    one = run(1, torch.get_num_threads())
    two = run(2, 1)
    ddp = run(2, 1, ddp=True)
    return {"one_process_all_threads_samples_per_s": round(steps * batch / one, 2),
            "two_processes_one_thread_samples_per_s": round(2 * steps * batch / two, 2),
            "speedup": round(2 * one / two, 2),
            "one_process_all_threads_s_per_step": round(one / steps, 4),
            "ddp_two_ranks_one_thread_s_per_step": round(ddp / steps, 4), "ddp_speedup": round(one / ddp, 2)}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--variant", default="tiny")
    ap.add_argument("--size", default="320x128", help="W x H, multiples of 64")
    ap.add_argument("--batch", type=int, default=2)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=4, help="steps per arm per round")
    ap.add_argument("--arms", default=",".join(DEFAULT_ARMS))
    ap.add_argument("--no-processes", action="store_true")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--arm-worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--ddp", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--threads", type=int, default=1, help=argparse.SUPPRESS)
    args = ap.parse_args()
    args.wh = tuple(int(v) for v in args.size.lower().split("x"))
    if args.worker:
        return _worker(args)
    if args.arm_worker:
        return _arm_worker(args)
    arms = [a for a in args.arms.split(",") if a]
    bad = sorted(set(arms) - set(ARMS))
    if bad:
        ap.error(f"--arms: unknown {', '.join(bad)}; choose from {', '.join(ARMS)}")
    w, h = args.wh
    peak = measured_peak()
    res = {"benchmark": "train_step_levers", "variant": args.variant, "size": [w, h], "batch": args.batch,
           "rounds": args.rounds, "steps_per_round": args.steps, "peak": peak,
           "arms": interleaved(arms, args.variant, w, h, args.batch, args.rounds, args.steps, peak)}
    if not args.no_processes:
        res["processes"] = processes(args.variant, w, h, args.batch, 4 * args.steps)
    res["machine"] = machine()
    print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
