"""Minimal reproduction of the heap corruption that aborts ``torch.compile`` of the DWARF training step on the CPU.

What it shows: the backward of two overlapping ``unfold``s (the ``band`` correlation's window view,
distill/student/corr.py ``_corr_band``; here the tiny student's level-4 flow correlation: B=2, 14×27 padded rows ×
columns, C=24, 14×13 windows every 8×7) compiled by inductor's C++ backend with more than one thread writes out of
bounds. The gradient is a zero-filled buffer accumulated into (``unfold_backward`` lowers to an atomic add); inductor
tiles that loop in 2-D to transpose it, and in torch 2.13.0 the tiled kernel's store (CppTile2DKernel.store)
offsets the index by the inner tile variable and the parallel atomic-add path (CppVecKernel.store, mode
"atomic_add") offsets it again through ``ops.index_expr`` (CppTile2DOverrides.index_expr). The generated C++ reads

    auto tmp2 = x2 + 648L*x1 + 1296L*x1_inner + 9072L*x0;   // the stride of x1 is 648: x1_inner counted twice
    atomic_add_vec<float, 2, 1>(out_ptr1, tmp2 + arange(16), tmp1);

so half the rows land up to 8,400 floats past the end of the 18,144-float gradient buffer: glibc notices on a later
malloc/free and aborts (rc 134: "corrupted double-linked list", "malloc_consolidate(): invalid chunk size",
"free(): invalid next size"), or the process dies of SIGSEGV (rc 139). The forward and ``backend="aot_eager"`` /
``"eager"`` are exact; one thread is exact too (inductor then emits a plain ``+=`` with no atomic add). Another
allocator (LD_PRELOAD of jemalloc or tcmalloc) does not fix it: the writes still go out of bounds and the gradient
is wrong. torch 2.14.1 fixes it (CppTile2DKernel.store passes the untransformed index to the atomic-add path):
``--patch`` applies the same change to the running torch (and bypasses inductor's caches, which would
otherwise hand back a kernel generated without it).

    python benchmarks/compile_repro.py [--backend inductor|aot_eager|eager] [--threads 2] [--patch]
    python benchmarks/compile_repro.py --matrix [--python PYTHON] [--out FILE]

``--matrix`` runs the repro in a fresh process (inductor's caches off) under each condition of MATRIX (allocators,
MALLOC_CHECK_, threads, backends, the fix) with ``--python``'s torch, and prints one JSON object: per condition the
exit code and the last line printed, with distill.machine.machine().

Observed on a 2-core AMD EPYC (family 26, AVX-512 with avx512_bf16, KVM), Debian glibc 2.36, GCC 12.2
(2.13: benchmarks/results/compile_epyc_avx512/repro_torch2.13.json, where a signal shows as rc -6 / -11):
- torch 2.13.0+cpu, inductor, 2 threads: killed by SIGABRT (rc 134; "malloc_consolidate(): invalid chunk size",
  "malloc(): corrupted top size", "corrupted double-linked list") or SIGSEGV (rc 139), every run; the same with
  MALLOC_CHECK_=3; with LD_PRELOAD=libjemalloc.so.2 or libtcmalloc_minimal.so.4 it finishes with the gradient
  wrong (max |diff| 8.6, exit 1; tcmalloc once died of SIGSEGV at exit).
- torch 2.13.0+cpu, inductor at 1 thread, aot_eager, eager, or inductor with ``--patch``: exact (diff 0).
- torch 2.14.1, inductor, 2 threads: exact.
Prints one line: torch version, backend, threads, and the max |difference| of the forward and of the gradient
against eager; exit 1 when the gradient differs.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

import torch

LIBS = Path("/usr/lib/x86_64-linux-gnu")
# (name, extra environment, extra arguments)
MATRIX = (
    ("inductor, 2 threads", {}, []),
    ("MALLOC_CHECK_=3", {"MALLOC_CHECK_": "3"}, []),
    ("LD_PRELOAD jemalloc", {"LD_PRELOAD": str(LIBS / "libjemalloc.so.2")}, []),
    ("LD_PRELOAD tcmalloc", {"LD_PRELOAD": str(LIBS / "libtcmalloc_minimal.so.4")}, []),
    ("inductor, 1 thread", {}, ["--threads", "1"]),
    ("aot_eager", {}, ["--backend", "aot_eager"]),
    ("eager", {}, ["--backend", "eager"]),
    ("inductor, 2 threads, --patch", {}, ["--patch"]),
)


def patch_inductor_tile2d_atomic_add() -> None:
    """Backport torch 2.14.1's fix to a running torch 2.13: a 2-D tiled C++ kernel passes the untransformed index to
    the vectorized parallel atomic add, which transforms it itself (through ops.index_expr)."""
    from torch._inductor import config
    from torch._inductor.codegen import cpp
    from torch._inductor.codegen.cpp import CppVecKernel

    def store(self, name, index, value, mode=None):
        index_t = self.rename_indexing(index)
        parallel_atomic = mode == "atomic_add" and (config.cpp.dynamic_threads or self.num_threads != 1)
        if parallel_atomic and not self.need_vec_transpose(index_t):
            if not value.is_vec:
                value = self.broadcast(value)
            return CppVecKernel.store(self, name, index_t, value, mode)
        return original(self, name, index, value, mode)

    original = cpp.CppTile2DKernel.store
    if getattr(original, "_double_offset_fix", False):
        return
    store._double_offset_fix = True
    cpp.CppTile2DKernel.store = store
    # inductor's caches key on the graph and the config, not on the patched source: a kernel generated before
    # it would load
    config.force_disable_caches = True


def windows(x: torch.Tensor) -> torch.Tensor:
    """x: B×Hp×Wp×C (a zero-padded channels-last feature map) -> the (B·nby·nbx)×C×(wy·wx) windows the band
    correlation multiplies its tiles with (14×13 windows every 8 rows and 7 columns: overlapping)."""
    win = x.unfold(1, 14, 8).unfold(2, 13, 7)  # B×nby×nbx×C×wy×wx, a view
    return win.reshape(-1, x.shape[-1], 14 * 13)


def matrix(python: str) -> dict:
    """Every MATRIX condition run in its own process: {"torch", "conditions": [{name, rc, last_line}], "machine"}."""
    from distill.machine import machine  # only here: the repro itself needs torch alone

    rows = []
    for name, env, extra in MATRIX:
        lib = env.get("LD_PRELOAD")
        if lib and not Path(lib).exists():
            rows.append({"condition": name, "rc": None, "last_line": f"{lib} not installed"})
            continue
        run = subprocess.run([python, __file__, *extra], capture_output=True, text=True, timeout=900,
                             env={**os.environ, "TORCHINDUCTOR_FORCE_DISABLE_CACHES": "1", **env})
        # the repro's own line (stdout) when it got that far, else what the process said last (glibc's message)
        said = run.stdout.strip().splitlines() or [ln for ln in run.stderr.splitlines() if ln.strip()]
        rows.append({"condition": name, "rc": run.returncode, "last_line": said[-1] if said else ""})
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    version = subprocess.run([python, "-c", "import torch; print(torch.__version__)"], capture_output=True,
                             text=True).stdout.strip()
    return {"benchmark": "compile_repro", "torch": version, "conditions": rows, "machine": machine()}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backend", default="inductor", help="torch.compile backend (inductor, aot_eager, eager)")
    ap.add_argument("--threads", type=int, default=2, help="torch threads (the bug needs more than 1)")
    ap.add_argument("--patch", action="store_true", help="apply torch 2.14.1's inductor fix first")
    ap.add_argument("--matrix", action="store_true", help="run every condition of MATRIX in its own process")
    ap.add_argument("--python", default=sys.executable, help="with --matrix: the interpreter (and torch) to run")
    ap.add_argument("--out", type=Path, help="with --matrix: also write the JSON here")
    args = ap.parse_args()
    if args.matrix:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
        text = json.dumps(matrix(args.python), indent=1)
        print(text)
        if args.out:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(text + "\n")
        return 0
    torch.set_num_threads(args.threads)
    if args.patch:
        patch_inductor_tile2d_atomic_add()
    g = torch.Generator().manual_seed(0)
    x = torch.randn(2, 14, 27, 24, generator=g).requires_grad_()
    y = windows(x)
    dy = torch.randn(y.shape, generator=g)
    (dx,) = torch.autograd.grad(y, x, dy)
    y2 = torch.compile(windows, backend=args.backend)(x)
    (dx2,) = torch.autograd.grad(y2, x, dy)
    fwd, grad = (y - y2).abs().max().item(), (dx - dx2).abs().max().item()
    print(f"torch {torch.__version__} backend={args.backend} threads={args.threads} patch={args.patch}: "
          f"forward max |diff| {fwd:.3g}, grad max |diff| {grad:.3g}", flush=True)
    return 0 if grad == 0 and fwd == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
