"""DWARF forward latency, FLOPs and achieved FLOP/s vs this machine's measured peak; bf16 error vs fp32.

    .venv/bin/python benchmarks/bench_student.py [--variants full,baseline] [--size 384x1280] [--reps 5]
        [--threads N] [--no-channels-last] [--compare-layouts] [--compare-impl] [--precisions fp32,bf16]
        [--device cuda] [--compile [MODE]] [--cuda-graphs]

Per variant: batch 1, torch.inference_mode, fp32 and bf16 autocast (fp16 too on CUDA), min/median latency (all
variants and precisions, and the matmul reference, timed in turns rep by rep),
FLOPs (distill.student.info: FlopCounterMode convs + analytic correlations), achieved FLOP/s and its ratio to the
peak in the same dtype (on a CPU benchmarks/peak.measured_peak, the best of GEMMs and oneDNN convolutions; on CUDA
a large matmul, timed in turns with the variants), and the relative error ||bf16 − fp32|| / ||fp32|| of the
refined level-2 output. Prints one JSON object with distill.machine.machine().

``--compare-impl``: per variant, the reference backend (``shift`` correlation, unfused estimator) and the
default one (``band`` correlation, fused backend, distill/student/backend.py) with the SAME weights, timed interleaved
(before, after, before, after, ...) in fp32, best of reps, with the 1-min load average at every rep: on a loaded
machine only such interleaved ratios mean anything.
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
from benchmarks.peak import measured_peak  # noqa: E402
from distill.machine import machine  # noqa: E402
from distill.student import build_student  # noqa: E402
from distill.student.info import student_info  # noqa: E402

DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16, "fp16": torch.float16}


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def matmul_flops(dtype: torch.dtype, device: str, n: int = 2048, reps: int = 5) -> float:
    """FLOP/s of an n×n @ n×n matmul (best of reps)."""
    a = torch.randn(n, n, device=device).to(dtype)
    b = torch.randn(n, n, device=device).to(dtype)
    torch.matmul(a, b)
    _sync(device)
    best = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        torch.matmul(a, b)
        _sync(device)
        best = min(best, time.perf_counter() - t)
    return 2 * n**3 / best


def _runner(model, imgs, precision: str, device: str, compile_: str | None, graphs: bool):
    """A zero-argument callable returning the level-2 output (fp32)."""
    kind = "cuda" if device.startswith("cuda") else "cpu"

    def fwd(*x):
        if precision == "fp32":
            return model(*x)[0]
        with torch.autocast(kind, dtype=DTYPES[precision]):
            return model(*x)[0]

    fn = torch.compile(fwd, mode=None if compile_ == "default" else compile_) if compile_ else fwd
    if graphs and kind == "cuda":
        try:
            return _captured(fn, imgs)
        except Exception as e:  # noqa: BLE001  (any capture failure: time the eager path and say why)
            # the GPU is lent for minutes: a failed capture must still leave an eager figure behind
            print(f"CUDA graph capture failed ({type(e).__name__}: {str(e)[:300]}); timing without it",
                  file=sys.stderr, flush=True)
            if torch.cuda.is_available():
                torch.cuda.synchronize()
            run = lambda: fn(*imgs)  # noqa: E731
            run.graph_error = f"{type(e).__name__}: {str(e)[:300]}"
            return run
    return lambda: fn(*imgs)


def _captured(fn, imgs):
    """fn(*imgs) captured in a CUDA graph after 3 warm-up calls on a side stream; returns the replay callable."""
    s = torch.cuda.Stream()
    s.wait_stream(torch.cuda.current_stream())
    with torch.cuda.stream(s):
        for _ in range(3):
            fn(*imgs)
    torch.cuda.current_stream().wait_stream(s)
    g = torch.cuda.CUDAGraph()
    with torch.cuda.graph(g):
        static_out = fn(*imgs)

    def replay():
        g.replay()
        return static_out

    return replay


def prepare(variant, size, precisions, device, channels_last, compile_, graphs) -> dict:
    """Model, inputs and one warmed-up runner per precision (the warm-up output kept for the bf16 error)."""
    torch.manual_seed(0)
    model = build_student(variant).eval().to(device)
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    model = model.to(memory_format=fmt)
    g = torch.Generator().manual_seed(1)
    imgs = [torch.rand(1, 3, *size, generator=g).to(device).contiguous(memory_format=fmt) for _ in range(4)]
    prep = {"info": student_info(variant, size), "runs": {}, "outs": {}, "setup": {}}
    with torch.inference_mode():
        for prec in precisions:
            t0 = time.perf_counter()
            run = _runner(model, imgs, prec, device, compile_, graphs)
            prep["outs"][prec] = run().float().clone()  # warm-up (and compile / capture)
            _sync(device)
            prep["setup"][prec] = round(time.perf_counter() - t0, 2)
            prep["runs"][prec] = run
            if getattr(run, "graph_error", None):
                prep.setdefault("graph_errors", {})[prec] = run.graph_error
    return prep


def time_once(run, device: str) -> float:
    with torch.inference_mode():
        t = time.perf_counter()
        run()
        _sync(device)
        return time.perf_counter() - t


def summarise(prep: dict, times: dict[str, list[float]], mm: dict[str, float]) -> dict:
    """The JSON row of one variant: latency per precision, achieved FLOP/s vs the peak ``mm`` (FLOP/s per
    precision), bf16 error and speed-up."""
    info = prep["info"]
    flops = info["flops_total"]
    row = {"params": info["params"], "flops": flops, "flops_counted": info["flops_counted"]}
    if prep.get("graph_errors"):
        row["cuda_graph_errors"] = prep["graph_errors"]  # those precisions were timed without a graph
    ref = prep["outs"][next(iter(prep["outs"]))]
    for prec, ts in times.items():
        best, med = min(ts), sorted(ts)[len(ts) // 2]
        r = {"latency_s_min": round(best, 5), "latency_s_median": round(med, 5), "warmup_s": prep["setup"][prec],
             "achieved_flops": round(flops / best),
             "fraction_of_peak": round(flops / best / mm[prec], 3) if mm.get(prec) else None}
        if "fp32" in row:
            out = prep["outs"][prec]
            r["rel_err_vs_fp32"] = float((out - ref).norm() / ref.norm())
            r["speedup_vs_fp32"] = round(row["fp32"]["latency_s_min"] / best, 2)
        row[prec] = r
    return row


def bench_variants(variants, size, precisions, reps, device, channels_last, compile_, graphs) -> tuple[dict, dict]:
    """Every (variant, precision) and the matmul rates, timed in turns rep by rep: this VM's speed drifts by
    10-40 % over minutes, so timing one variant after the other compared different machines."""
    preps = {v: prepare(v, size, precisions, device, channels_last, compile_, graphs) for v in variants}
    times = {v: {p: [] for p in precisions} for v in variants}
    cuda = device.startswith("cuda")
    if cuda:
        mm_best = {p: 0.0 for p in precisions}
    else:
        peak = measured_peak()
        mm_best = {p: peak[p]["gflops"] * 1e9 for p in precisions if p in peak}
    for _ in range(reps):
        for p in precisions if cuda else ():
            mm_best[p] = max(mm_best[p], matmul_flops(DTYPES[p], device, reps=2))
        for v in variants:
            for p in precisions:
                times[v][p].append(time_once(preps[v]["runs"][p], device))
    return {v: summarise(preps[v], times[v], mm_best) for v in variants}, mm_best


def compare_impl(variant, size, reps, channels_last) -> dict:
    """Interleaved fp32 latency of the reference backend (with ``shift``) vs the default path (same weights)."""
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    torch.manual_seed(0)
    after = build_student(variant).eval().to(memory_format=fmt)
    before = build_student(variant, corr_impl="shift").eval().to(memory_format=fmt)
    before.load_state_dict(after.state_dict())
    before.backend = "reference"
    g = torch.Generator().manual_seed(1)
    imgs = [torch.rand(1, 3, *size, generator=g).contiguous(memory_format=fmt) for _ in range(4)]
    ts: dict[str, list[float]] = {"before": [], "after": []}
    loads = []
    with torch.inference_mode():
        ref, out = before(*imgs)[0], after(*imgs)[0]  # warm-up
        for _ in range(reps):
            for name, m in (("before", before), ("after", after)):
                t = time.perf_counter()
                m(*imgs)
                ts[name].append(time.perf_counter() - t)
            loads.append(round(os.getloadavg()[0], 2))
    b, a = min(ts["before"]), min(ts["after"])
    return {"before_s_min": round(b, 4), "after_s_min": round(a, 4), "speedup": round(b / a, 3),
            "before_s": [round(t, 4) for t in ts["before"]], "after_s": [round(t, 4) for t in ts["after"]],
            "loadavg_1min": loads, "max_rel_diff": float((out - ref).abs().max() / ref.abs().max())}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--variants", default="full,dense-3dcorr,dense,baseline,tiny")
    ap.add_argument("--size", default="384x1280")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--threads", type=int, default=0, help="torch threads (0 = leave torch's default)")
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--no-channels-last", action="store_true")
    ap.add_argument("--compare-layouts", action="store_true", help="also run the first variant in NCHW")
    ap.add_argument("--compare-impl", action="store_true", help="also time the pre-optimisation path, interleaved")
    ap.add_argument("--compile", nargs="?", const="default", default=None,
                    help="torch.compile the forward; optional mode (default, max-autotune-no-cudagraphs, ...). "
                         "max-autotune took minutes on the CPU for tiny at 128x256, so the default mode is plain")
    ap.add_argument("--cuda-graphs", action="store_true", help="capture the forward in a CUDA graph")
    ap.add_argument("--precisions", default=None,
                    help="comma list of fp32, bf16, fp16 (default fp32,bf16, and fp16 on CUDA); with --compile "
                         "each one is a separate compile")
    args = ap.parse_args()
    if args.threads:
        torch.set_num_threads(args.threads)
    h, w = (int(v) for v in args.size.split("x"))
    precisions = ["fp32", "bf16"] + (["fp16"] if args.device.startswith("cuda") else [])
    if args.precisions:
        precisions = args.precisions.split(",")
        bad = set(precisions) - set(DTYPES)
        if bad:
            ap.error(f"unknown precisions {sorted(bad)}; expected some of {sorted(DTYPES)}")
    variants = args.variants.split(",")
    load0 = os.getloadavg()
    impl_cmp = {}
    if args.compare_impl:
        for v in variants:
            impl_cmp[v] = compare_impl(v, (h, w), args.reps, not args.no_channels_last)
            print(f"{v} before/after: {json.dumps(impl_cmp[v])}", file=sys.stderr, flush=True)
    res, mm = bench_variants(variants, (h, w), precisions, args.reps, args.device, not args.no_channels_last,
                             args.compile, args.cuda_graphs)
    for v in variants:
        print(f"{v}: {json.dumps(res[v])}", file=sys.stderr, flush=True)
    layouts = None
    if args.compare_layouts:
        other, _ = bench_variants(variants[:1], (h, w), precisions, args.reps, args.device, args.no_channels_last,
                                  args.compile, args.cuda_graphs)
        layouts = {"variant": variants[0], "channels_last": not args.no_channels_last,
                   "other_layout": other[variants[0]]}
    print(json.dumps({"benchmark": "student", "size": [h, w], "batch": 1, "device": args.device,
                      "channels_last": not args.no_channels_last, "compile": args.compile,
                      "cuda_graphs": args.cuda_graphs, "peak_flops": {k: round(v) for k, v in mm.items()},
                      "threads": torch.get_num_threads(), "loadavg_start": load0, "loadavg_end": os.getloadavg(),
                      "results": res, "impl_comparison": impl_cmp or None, "layout_comparison": layouts,
                      "machine": machine()}, indent=2))


if __name__ == "__main__":
    main()
