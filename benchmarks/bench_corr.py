"""Correlation layers: forward+backward time and peak memory of each implementation vs the naive loop.

    .venv/bin/python benchmarks/bench_corr.py [--threads 2] [--reps 5] [--compile]

Shapes are DWARF's level-2 and level-3 volumes at 1280×384, batch 1 (2D: 81 shifts; 1D: 9; 3D: 9-channel input).
Peak memory: torch.profiler's allocator events (CPU), peak bytes allocated above the start of the call.
Prints one JSON object (with benchmarks._machine.machine()).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from benchmarks._machine import machine  # noqa: E402
from students.dwarf.corr import DEFAULT_IMPL, IMPLS, correlation  # noqa: E402

CASES = {  # name: (C, H, W, rx, ry)
    "2d_level2": (32, 96, 320, 4, 4),
    "1d_level2": (32, 96, 320, 4, 0),
    "3d_level2": (9, 96, 320, 4, 4),
    "2d_level3": (64, 48, 160, 4, 4),
}


def _fwd_bwd(fn, a, b):
    a.grad = b.grad = None
    out = fn(a, b)
    out.backward(torch.ones_like(out))
    return out


def _time(fn, a, b, reps):
    _fwd_bwd(fn, a, b)  # warm-up
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        _fwd_bwd(fn, a, b)
        ts.append(time.perf_counter() - t)
    return min(ts), sorted(ts)[len(ts) // 2]


def _peak_mem(fn, a, b) -> int:
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU], profile_memory=True) as prof:
        _fwd_bwd(fn, a, b)
    cur = peak = 0
    mem = [e for e in prof.events() if e.name == "[memory]"]  # one event per allocation (+) / free (−)
    for ev in sorted(mem, key=lambda e: e.time_range.start):
        cur += ev.cpu_memory_usage
        peak = max(peak, cur)
    return int(peak)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--compile", action="store_true", help="also try torch.compile of the naive loop")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    torch.manual_seed(0)
    results = {}
    for case, (c, h, w, rx, ry) in CASES.items():
        a = torch.randn(1, c, h, w, requires_grad=True)
        b = torch.randn(1, c, h, w, requires_grad=True)
        row = {}
        fns = {n: (lambda x, y, n=n, r=(rx, ry): correlation(x, y, *r, n)) for n in IMPLS}
        if args.compile:
            t0 = time.perf_counter()
            try:
                comp = torch.compile(lambda x, y, r=(rx, ry): correlation(x, y, *r, "naive"))
                _fwd_bwd(comp, a, b)
                fns["naive+compile"] = comp
                row["naive+compile_compile_s"] = round(time.perf_counter() - t0, 1)
            except Exception as e:  # compile needs a C++ toolchain; record why it was skipped
                row["naive+compile_error"] = f"{type(e).__name__}: {str(e)[:200]}"
        ref = _fwd_bwd(fns["naive"], a, b).detach()
        ga_ref = a.grad.clone()
        for name, fn in fns.items():
            best, median = _time(fn, a, b, args.reps)
            out = _fwd_bwd(fn, a, b).detach()
            row[name] = {
                "fwd_bwd_s_min": round(best, 5),
                "fwd_bwd_s_median": round(median, 5),
                "alloc_bytes": _peak_mem(fn, a, b),
                "max_abs_err_vs_naive": float((out - ref).abs().max()),
                "max_abs_grad_err_vs_naive": float((a.grad - ga_ref).abs().max()),
            }
        for name in fns:
            row[name]["speedup_vs_naive"] = round(row["naive"]["fwd_bwd_s_min"] / row[name]["fwd_bwd_s_min"], 2)
        results[case] = {"shape": [1, c, h, w], "rx": rx, "ry": ry, **row}
    print(json.dumps({"benchmark": "corr", "default_impl": DEFAULT_IMPL, "threads": args.threads,
                      "results": results, "machine": machine()}, indent=2))


if __name__ == "__main__":
    main()
