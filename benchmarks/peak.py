"""This machine's real arithmetic ceiling: the best rate of several GEMM and convolution shapes, per precision.

    .venv/bin/python benchmarks/peak.py [--threads 0] [--reps 5] [--quick]

One MKL sgemm is a poor ceiling: on AMD CPUs it takes a slow path and reaches half of what oneDNN's convolutions
do on the same cores. So the probe times, in fp32 and bf16, on each thread count from 1 to all cores:

  matmul  square 1024², 2048², 4096² and the tall im2col shape of a 3×3 conv (M = 32768, K = 1152, N = 128)
  conv    3×3, 128→128 and 256→256 channels on 4×C×96×320, NCHW and channels_last (oneDNN through torch)

(``--quick``: the 2048² matmul and the channels_last convs.)

A measured peak is the best rate over shapes and backends at the thread count a benchmark runs with
(:func:`measured_peak`); the JSON also gives the theoretical peak where this CPU's vector width and FMA pipes
are known (:func:`theoretical_peak`: cores × clock × FLOPs per cycle, the clock being /proc/cpuinfo's, which a VM
may report below the boost clock, so measured rates can exceed it). Other benchmarks divide their achieved rate
(FLOPs counted by :func:`counted_flops`) by :func:`measured_peak`. Prints one JSON object with the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import torch
import torch.nn.functional as F
from torch.utils.flop_counter import FlopCounterMode

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from distill.machine import cpu_features, machine  # noqa: E402

DTYPES = {"fp32": torch.float32, "bf16": torch.bfloat16}
MATMULS = ((1024, 1024, 1024), (2048, 2048, 2048), (4096, 4096, 4096), (32768, 1152, 128))  # (M, K, N)
CONVS = ((4, 128, 96, 320), (4, 256, 96, 320))  # (B, C, H, W), 3×3, C→C
QUICK_MATMULS, QUICK_CONVS = MATMULS[1:2], CONVS  # the quick probe (measured_peak): the full probe's best rows


def _best_seconds(fn: Callable[[], object], reps: int) -> float:
    fn()  # warm-up: oneDNN builds its primitive, the allocator its pool
    best = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t)
    return best


def matmul_rate(m: int, k: int, n: int, dtype: torch.dtype, reps: int) -> float:
    """FLOP/s of one (m×k)·(k×n) product in ``dtype``."""
    g = torch.Generator().manual_seed(0)
    a, b = torch.rand(m, k, generator=g).to(dtype), torch.rand(k, n, generator=g).to(dtype)
    return 2 * m * k * n / _best_seconds(lambda: a @ b, reps)


def conv_rate(bsz: int, c: int, h: int, w: int, dtype: torch.dtype, channels_last: bool, reps: int) -> float:
    """FLOP/s of one 3×3, stride 1, padding 1 convolution C→C on B×C×H×W in ``dtype`` and layout."""
    fmt = torch.channels_last if channels_last else torch.contiguous_format
    g = torch.Generator().manual_seed(0)
    x = torch.rand(bsz, c, h, w, generator=g).to(dtype).contiguous(memory_format=fmt)
    wt = (torch.rand(c, c, 3, 3, generator=g) - 0.5).to(dtype).contiguous(memory_format=fmt)
    with torch.inference_mode():
        return 2 * bsz * c * c * 9 * h * w / _best_seconds(lambda: F.conv2d(x, wt, padding=1), reps)


def probe(threads: int, reps: int, quick: bool = False) -> list[dict]:
    """Every (backend, shape, layout, precision) at ``threads`` threads: rows {op, shape, precision, gflops}."""
    before = torch.get_num_threads()
    torch.set_num_threads(threads)
    rows = []
    try:
        for prec, dt in DTYPES.items():
            for m, k, n in QUICK_MATMULS if quick else MATMULS:
                rows.append({"op": "matmul", "shape": [m, k, n], "precision": prec, "threads": threads,
                             "gflops": round(matmul_rate(m, k, n, dt, reps) / 1e9, 1)})
            for shape in QUICK_CONVS if quick else CONVS:
                for cl in (True,) if quick else (False, True):
                    rows.append({"op": "conv3x3_" + ("channels_last" if cl else "nchw"), "shape": list(shape),
                                 "precision": prec, "threads": threads,
                                 "gflops": round(conv_rate(*shape, dt, cl, reps) / 1e9, 1)})
    finally:
        torch.set_num_threads(before)
    return rows


def measured_peak(threads: int | None = None, reps: int = 5, quick: bool = True) -> dict[str, dict]:
    """{precision: {"gflops", "op", "shape"}}: the fastest probe row per precision at ``threads`` (torch's
    current count unless given). ``quick`` probes one matmul and the channels_last convs (about 15 s on 2
    cores): the full probe's best rows were those convs on the machines measured (benchmarks/results/peak_*)."""
    return best_rows(probe(threads or torch.get_num_threads(), reps, quick))


def best_rows(rows: list[dict]) -> dict[str, dict]:
    """{precision: {"gflops", "op", "shape"}} of the fastest of ``rows`` (probe's) per precision."""
    best: dict[str, dict] = {}
    for r in rows:
        if r["gflops"] > best.get(r["precision"], {}).get("gflops", 0.0):
            best[r["precision"]] = {"gflops": r["gflops"], "op": r["op"], "shape": r["shape"]}
    return best


# FLOPs per cycle per core, by the vector unit: (fp32, bf16). Zen 5 (family 26) has two 512-bit FMA pipes and
# native 512-bit vdpbf16ps; Zen 4 (family 25) runs 512-bit FMAs as two 256-bit halves on its two pipes (the
# throughput of one 512-bit pipe) with avx512_bf16; Intel server cores with AMX: two 512-bit FMA ports and the
# AMX tile unit (1024 bf16 FLOPs per cycle); AVX2 cores: two 256-bit FMA pipes and no bf16 arithmetic
PER_CYCLE = {"zen5": (64, 128), "zen4": (32, 64), "intel_amx": (64, 1024), "avx2": (32, None)}


def _cpu_kind() -> str | None:
    feats = set(cpu_features())
    try:
        with open("/proc/cpuinfo") as f:
            info = f.read()
    except OSError:
        return None
    family = next((int(line.split(":")[1]) for line in info.splitlines() if line.startswith("cpu family")), None)
    if "AuthenticAMD" in info and "avx512f" in feats:
        return {26: "zen5", 25: "zen4"}.get(family)
    if "GenuineIntel" in info and "amx_bf16" in feats:
        return "intel_amx"
    if "avx2" in feats and "fma" in feats and "avx512f" not in feats:
        return "avx2"
    return None


def _clock_ghz() -> float | None:
    try:
        with open("/proc/cpuinfo") as f:
            mhz = [float(line.split(":")[1]) for line in f if line.startswith("cpu MHz")]
    except (OSError, ValueError):
        return None
    return max(mhz) / 1000 if mhz else None


def theoretical_peak(threads: int) -> dict | None:
    """{kind, clock_ghz, fp32_gflops, bf16_gflops} for ``threads`` cores, or None where the CPU is not in
    :data:`PER_CYCLE` or the clock is unknown."""
    kind, ghz = _cpu_kind(), _clock_ghz()
    if kind is None or ghz is None:
        return None
    fp32, bf16 = PER_CYCLE[kind]
    return {"kind": kind, "clock_ghz": round(ghz, 3), "cores": threads,
            "fp32_gflops": round(threads * ghz * fp32, 1),
            "bf16_gflops": round(threads * ghz * bf16, 1) if bf16 else None}


def counted_flops(fn: Callable[[], torch.Tensor], backward: bool = True) -> dict[str, int]:
    """{"forward", "backward"}: the FLOPs torch.utils.flop_counter counts (matmuls and convolutions) in ``fn()``
    and, when ``backward``, in the backward of the scalar it returns. Elementwise ops are not counted, so a rate
    from these counts is the rate of the arithmetic that can approach the peak."""
    with FlopCounterMode(display=False) as fwd:
        out = fn()
    n_fwd = fwd.get_total_flops()
    n_bwd = 0
    if backward:
        with FlopCounterMode(display=False) as bwd:
            out.backward()
        n_bwd = bwd.get_total_flops()
    return {"forward": n_fwd, "backward": n_bwd}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, default=0, help="probe only this thread count (0: 1 up to all cores)")
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="one matmul and one conv shape")
    args = ap.parse_args()
    counts = [args.threads] if args.threads else list(range(1, (os.cpu_count() or 1) + 1))
    rows = [r for t in counts for r in probe(t, args.reps, args.quick)]
    peaks = {str(t): {"measured": best_rows([r for r in rows if r["threads"] == t]),
                      "theoretical": theoretical_peak(t)} for t in counts}
    print(json.dumps({"benchmark": "peak", "reps": args.reps, "peak": peaks, "rows": rows,
                      "loadavg": os.getloadavg(), "machine": machine()}, indent=1))


if __name__ == "__main__":
    main()
