"""Correlation layers: forward+backward time and peak memory of each implementation vs the naive loop.

    .venv/bin/python benchmarks/corr_impls/bench_corr.py [--threads 2] [--reps 9]

Shapes are DWARF's level-2 and level-3 volumes at 1280×384, batch 1 (2D: 81 shifts; 1D: 9; 3D: 9-channel input),
on NCHW inputs and (``_cl``) on channels_last ones, the model's layout; the naive loop runs on the same inputs.
Peak memory: growth of the peak RSS of a fresh process over one forward+backward (subprocess per impl).
Timing runs with glibc keeping freed memory (distill.labels.memory, as in ``distill train``) and the order of the
implementations rotating rep by rep.
``compiled`` is timed after its first call (the compile, whose seconds are reported apart).
Prints one JSON object (with distill.machine.machine()).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from benchmarks.corr_impls import IMPLS  # noqa: E402
from distill.labels.memory import keep_freed_memory  # noqa: E402
from distill.machine import machine  # noqa: E402
from distill.student.corr import default_impl  # noqa: E402

CASES = {  # name: (C, H, W, rx, ry, channels_last)
    "2d_level2": (32, 96, 320, 4, 4, False),
    "1d_level2": (32, 96, 320, 4, 0, False),
    "3d_level2": (9, 96, 320, 4, 4, False),
    "2d_level3": (64, 48, 160, 4, 4, False),
    # the model's layout (its features are channels_last; the official TF code is NHWC too)
    "2d_level2_cl": (32, 96, 320, 4, 4, True),
    "1d_level2_cl": (32, 96, 320, 4, 0, True),
    "3d_level2_cl": (9, 96, 320, 4, 4, True),
}


def _inputs(c: int, h: int, w: int, channels_last: bool) -> tuple[torch.Tensor, torch.Tensor]:
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    return tuple(torch.randn(1, c, h, w).contiguous(memory_format=fmt).requires_grad_() for _ in range(2))


def _fwd_bwd(fn, a, b):
    a.grad = b.grad = None
    out = fn(a, b)
    out.backward(torch.ones_like(out))
    return out


def _time_interleaved(fns: dict, a, b, reps: int) -> dict[str, list[float]]:
    """Seconds of each fwd+bwd, the implementations taking turns rep by rep (one warm-up each first): the
    VM's speed drifts. The order rotates every rep: in a fixed order the impl after ``grouped`` (which frees
    1.2 GiB) always paid for it (fresh page faults, presumably), and ``band`` measured 31 ms where the same code
    one slot later measured 21 ms (2d_level3); rotating and keeping freed memory closed the gap."""
    for fn in fns.values():
        _fwd_bwd(fn, a, b)
    times: dict[str, list[float]] = {n: [] for n in fns}
    names = list(fns)
    for rep in range(reps):
        for name in names[rep % len(names):] + names[: rep % len(names)]:
            fn = fns[name]
            t = time.perf_counter()
            _fwd_bwd(fn, a, b)
            times[name].append(time.perf_counter() - t)
    return times


def _rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def _hwm_bytes() -> int:
    """Peak RSS since the last reset (VmHWM)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    raise OSError("no VmHWM in /proc/self/status")


def _child_peak(case: str, impl: str) -> None:
    """In a fresh process: peak RSS growth (bytes) of one forward+backward, printed on stdout."""
    c, h, w, rx, ry, cl = CASES[case]
    torch.set_num_threads(1)
    a, b = _inputs(c, h, w, cl)
    small = (torch.randn(1, c, 8, 8, requires_grad=True), torch.randn(1, c, 8, 8, requires_grad=True))
    fn = IMPLS[impl]
    _fwd_bwd(lambda x, y: fn(x, y, rx, ry), *small)  # runtime start-up is not the layer's memory
    with open("/proc/self/clear_refs", "w") as f:  # "5" resets the peak-RSS counter (Linux >= 4.0)
        f.write("5")
    base = _rss_bytes()
    _fwd_bwd(lambda x, y: fn(x, y, rx, ry), a, b)
    peak = _hwm_bytes()
    print(max(peak - base, 0))


def _peak_mem(case: str, impl: str) -> int | None:
    """Peak RSS growth of one forward+backward, measured in a subprocess (the CPU allocator keeps no peak stat;
    torch.profiler's memory events took > 10 GB of host memory on these loops)."""
    r = subprocess.run([sys.executable, __file__, "--child", case, impl], capture_output=True, text=True, timeout=300)
    try:
        return int(r.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return None


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--reps", type=int, default=9)
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.child:
        _child_peak(*args.child)
        return
    torch.set_num_threads(args.threads)
    keep_freed_memory()  # as `distill train` does: steady-state allocations, not the OS's page faults
    torch.manual_seed(0)
    results = {}
    for case, (c, h, w, rx, ry, cl) in CASES.items():
        a, b = _inputs(c, h, w, cl)
        row = {}
        fns = {n: (lambda x, y, fn=fn, r=(rx, ry): fn(x, y, *r)) for n, fn in IMPLS.items()}
        t0 = time.perf_counter()
        _fwd_bwd(fns["compiled"], a, b)
        row["compiled_first_call_s"] = round(time.perf_counter() - t0, 1)
        ref = _fwd_bwd(fns["naive"], a, b).detach()
        ga_ref = a.grad.clone()
        times = _time_interleaved(fns, a, b, args.reps)
        for name, fn in fns.items():
            best, median = min(times[name]), sorted(times[name])[len(times[name]) // 2]
            out = _fwd_bwd(fn, a, b).detach()
            row[name] = {
                "fwd_bwd_s_min": round(best, 5),
                "fwd_bwd_s_median": round(median, 5),
                "peak_rss_growth_bytes": _peak_mem(case, name),
                "max_abs_err_vs_naive": float((out - ref).abs().max()),
                "max_abs_grad_err_vs_naive": float((a.grad - ga_ref).abs().max()),
            }
        for name in fns:
            row[name]["speedup_vs_naive"] = round(row["naive"]["fwd_bwd_s_min"] / row[name]["fwd_bwd_s_min"], 2)
        results[case] = {"shape": [1, c, h, w], "rx": rx, "ry": ry, "channels_last": cl, **row}
    # one level-2 volume set of the full model: two 1D, one 3D and one 2D correlation, per layout
    level2, level2_speedup, default = {}, {}, {}
    for layout, sfx in (("nchw", ""), ("channels_last", "_cl")):
        parts = {f"1d_level2{sfx}": 2, f"3d_level2{sfx}": 1, f"2d_level2{sfx}": 1}
        t = {n: sum(k * results[c][n]["fwd_bwd_s_min"] for c, k in parts.items()) for n in IMPLS}
        default[layout] = {c: default_impl(results[c]["ry"], results[c]["channels_last"]) for c in parts}
        t["default"] = sum(k * results[c][default[layout][c]]["fwd_bwd_s_min"] for c, k in parts.items())
        level2[layout] = t
        level2_speedup[layout] = {n: round(t["naive"] / v, 2) for n, v in t.items()}
    print(json.dumps({"benchmark": "corr", "level2_volume_set_s": level2, "level2_speedup_vs_naive": level2_speedup,
                      "default_impl": default, "threads": args.threads, "results": results, "machine": machine()},
                     indent=2))


if __name__ == "__main__":
    main()
