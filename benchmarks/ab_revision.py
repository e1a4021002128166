"""Interleaved A/B of the training step between a git revision and this working tree, in one run.

    .venv/bin/python benchmarks/ab_revision.py --rev HEAD~1 [--variant tiny] [--shape 320x128x2] [--rounds 5]
        [--steps 4] [--threads 1]

Each side is a long-lived worker process importing its own checkout (the revision is checked out into a
temporary git worktree): both build benchmarks.bench_train.training_step (forward, KITTI loss + weight decay,
backward, Adam; seeded, on a fixed random batch) and warm it up; then the rounds alternate, one side at a time,
each running ``--steps`` steps, so a shared VM's drift hits both alike. Per side: the median over rounds of the
per-round mean seconds per step; ``speedup`` = rev / tree (> 1: the tree is faster). The worker of the revision
uses the revision's bench_train, so the step itself must exist there. Prints one JSON object with the machine.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from distill.machine import machine  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
# the worker: argv = checkout, variant, w, h, batch, threads; reads a step count per line, answers seconds per step
WORKER = """
import sys, time
sys.path.insert(0, sys.argv[1])
import torch
torch.set_num_threads(int(sys.argv[6]))
from benchmarks.bench_train import training_step
step, _ = training_step(sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), int(sys.argv[5]))
step(); step()
print("ready", flush=True)
for line in sys.stdin:
    n = int(line); t = time.perf_counter()
    for _ in range(n):
        step()
    print((time.perf_counter() - t) / n, flush=True)
"""


def _worker(checkout: Path, args, w: int, h: int, b: int) -> subprocess.Popen:
    p = subprocess.Popen([sys.executable, "-c", WORKER, str(checkout), args.variant, str(w), str(h), str(b),
                          str(args.threads)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, cwd=checkout)
    if p.stdout.readline().strip() != "ready":
        raise SystemExit(f"the worker of {checkout} did not start (exit {p.wait()})")
    return p


def _ask(p: subprocess.Popen, steps: int) -> float:
    p.stdin.write(f"{steps}\n")
    p.stdin.flush()
    return float(p.stdout.readline())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rev", required=True, help="the git revision to compare against (e.g. HEAD~1)")
    ap.add_argument("--variant", default="tiny")
    ap.add_argument("--shape", default="320x128x2", help="WxHxBATCH")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--steps", type=int, default=4)
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    w, h, b = (int(v) for v in args.shape.split("x"))
    rev = subprocess.run(["git", "rev-parse", args.rev], cwd=REPO, capture_output=True, text=True, check=True)
    sha = rev.stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        old = Path(tmp) / "rev"
        subprocess.run(["git", "worktree", "add", "--detach", str(old), sha], cwd=REPO, check=True,
                       capture_output=True)
        try:
            sides = {"rev": _worker(old, args, w, h, b), "tree": _worker(REPO, args, w, h, b)}
            times = {k: [] for k in sides}
            for _ in range(args.rounds):
                for k, p in sides.items():
                    times[k].append(_ask(p, args.steps))
            for p in sides.values():
                p.stdin.close()
                p.wait()
        finally:
            subprocess.run(["git", "worktree", "remove", "--force", str(old)], cwd=REPO, capture_output=True)
    med = {k: statistics.median(v) for k, v in times.items()}
    print(json.dumps({"machine": machine(), "rev": sha, "variant": args.variant, "size": [w, h], "batch": b,
                      "threads": args.threads, "rounds": args.rounds, "steps_per_round": args.steps,
                      "s_per_step": {k: round(v, 4) for k, v in med.items()},
                      "rounds_s_per_step": {k: [round(x, 4) for x in v] for k, v in times.items()},
                      "speedup": round(med["rev"] / med["tree"], 3)}, indent=1))


if __name__ == "__main__":
    main()
