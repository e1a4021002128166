"""Impl ``kernel``: the correlation as a hand-written C kernel (kernel.c), built at first use, called via ctypes.

The build needs nothing but a C compiler with OpenMP (``$CC``, else ``cc``/``gcc``): no torch headers, so it takes
about a second instead of the half minute of a torch C++ extension (``torch.utils.cpp_extension.load_inline``
took 34.5 s for an empty function on the dev VM). The library is cached under ``$DISTILL_KERNEL_CACHE`` (default
``~/.cache/distill/kernels``), keyed by the source, the compiler's version and this CPU's flags (it is built with
``-march=native``, so a home directory shared by a cluster's different nodes gets one build per CPU kind). It is
written under a temporary name and renamed into place, so a build that dies is never loaded.

OpenMP: the library asks for ``libgomp.so.1``, the soname of the GNU OpenMP runtime torch's Linux wheels ship and
have already loaded, so the dynamic loader binds it to torch's copy: one thread pool, sized per call with
``torch.get_num_threads()``.
CPU tensors only; float32 and float64 run natively, other dtypes (bf16 under autocast) in float32 and are cast back.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

import torch

from distill.labels.atomic import atomic_path

SOURCE = Path(__file__).with_name("kernel.c")
CFLAGS = ("-O3", "-march=native", "-fopenmp", "-fPIC", "-std=c99")
_SUFFIX = {torch.float32: "_f32", torch.float64: "_f64"}


class KernelBuildError(RuntimeError):
    """The C kernel could not be built or loaded (no compiler, no OpenMP, a failed compile)."""


def _compiler() -> list[str]:
    """$CC when set (it must exist: a typo is not silently replaced), else cc or gcc."""
    env = os.environ.get("CC", "").split()
    if env:
        if shutil.which(env[0]):
            return env
        raise KernelBuildError(f"correlation impl 'kernel': CC={env[0]!r} is not an executable on PATH")
    for cc in ("cc", "gcc"):
        if shutil.which(cc):
            return [cc]
    raise KernelBuildError("correlation impl 'kernel' needs a C compiler with OpenMP: neither cc nor gcc is on "
                           "PATH (set CC, or use an eager impl such as band or shift)")


def _cpu_flags() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):
                return line
    except OSError:
        pass
    return platform.processor() or platform.machine()


def _cache_dir() -> Path:
    root = os.environ.get("DISTILL_KERNEL_CACHE")
    return Path(root) if root else Path.home() / ".cache" / "distill" / "kernels"


def _run(cmd: list[str]) -> str:
    p = subprocess.run(cmd, capture_output=True, text=True)
    if p.returncode != 0:
        raise KernelBuildError(f"building {SOURCE} failed ({' '.join(cmd)}):\n{(p.stderr or p.stdout)[-2000:]}")
    return p.stdout


def build(cache_dir: Path | None = None) -> Path:
    """The path of the compiled library, building it if this source/compiler/CPU has no cached build."""
    cc = _compiler()
    version = (_run([*cc, "--version"]).splitlines() or [""])[0]
    key = hashlib.sha256("\n".join([SOURCE.read_text(), " ".join(cc), version, " ".join(CFLAGS), _cpu_flags()])
                         .encode()).hexdigest()[:16]
    out_dir = cache_dir or _cache_dir()
    lib = out_dir / f"corr_kernel_{key}.so"
    if lib.exists():
        return lib
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(dir=out_dir, prefix=".build-") as tmp:
            objs = []
            for real, sfx in (("float", "_f32"), ("double", "_f64")):
                obj = str(Path(tmp) / f"corr{sfx}.o")
                _run([*cc, *CFLAGS, f"-DREAL={real}", f"-DSFX={sfx}", "-c", str(SOURCE), "-o", obj])
                objs.append(obj)
            # atomic: concurrent builders (test workers) each rename a complete file; a cache needs no fsync
            with atomic_path(lib, fsync=False) as part:
                _run([*cc, "-shared", "-fopenmp", *objs, "-o", str(part)])
    except OSError as e:
        raise KernelBuildError(f"correlation impl 'kernel': cannot build into {out_dir} ({e}); "
                               "set DISTILL_KERNEL_CACHE to a writable directory") from e
    return lib


@functools.lru_cache(maxsize=1)
def _library() -> ctypes.CDLL:
    path = build()
    try:
        lib = ctypes.CDLL(str(path))
    except OSError as e:
        raise KernelBuildError(f"loading the correlation kernel {path} failed: {e}") from e
    args = [ctypes.c_void_p] * 3 + [ctypes.c_long] * 6 + [ctypes.c_double, ctypes.c_int]
    for sfx in _SUFFIX.values():
        for name in ("corr_fwd", "corr_bwd_a", "corr_bwd_b"):
            fn = getattr(lib, name + sfx)
            fn.argtypes, fn.restype = args, None
    return lib


def _call(name: str, x: torch.Tensor, y: torch.Tensor, out: torch.Tensor, rx: int, ry: int, c: int) -> None:
    n, _, h, w = out.shape
    fn = getattr(_library(), name + _SUFFIX[out.dtype])
    fn(x.data_ptr(), y.data_ptr(), out.data_ptr(), n, c, h, w, rx, ry, 1.0 / c, torch.get_num_threads())


class _KernelCorr(torch.autograd.Function):
    """forward: one kernel call; backward: one call per input gradient asked for (both read only g and the
    other input, so nothing but the two inputs is kept)."""

    @staticmethod
    def forward(ctx, a, b, rx, ry):  # noqa: D401 - autograd signature
        ctx.save_for_backward(a, b)
        ctx.r = (rx, ry)
        n, c, h, w = a.shape
        out = a.new_empty(n, (2 * rx + 1) * (2 * ry + 1), h, w)
        _call("corr_fwd", a, b, out, rx, ry, c)
        return out

    @staticmethod
    def backward(ctx, g):
        a, b = ctx.saved_tensors
        rx, ry = ctx.r
        g = g.contiguous()
        c = a.shape[1]
        ga = gb = None
        if ctx.needs_input_grad[0]:
            ga = torch.empty_like(a)
            _call("corr_bwd_a", g, b, ga, rx, ry, c)
        if ctx.needs_input_grad[1]:
            gb = torch.empty_like(b)
            _call("corr_bwd_b", g, a, gb, rx, ry, c)
        return ga, gb, None, None


def corr_kernel(a: torch.Tensor, b: torch.Tensor, rx: int, ry: int) -> torch.Tensor:
    """The correlation (distill.student.corr.correlation's contract) by the C kernel: B×K×H×W in a's layout.

    Raises ValueError for non-CPU tensors and KernelBuildError when the kernel cannot be built."""
    if a.device.type != "cpu" or b.device.type != "cpu":
        raise ValueError(f"correlation impl 'kernel' runs on CPU tensors only, got {a.device}; use band or shift")
    dtype = a.dtype
    work = dtype if dtype in _SUFFIX else torch.float32
    channels_last = a.shape[1] > 1 and a.is_contiguous(memory_format=torch.channels_last)
    out = _KernelCorr.apply(a.to(work).contiguous(), b.to(work).contiguous(), rx, ry)
    if channels_last:  # hand the next conv the layout it was given (the model runs channels_last)
        out = out.contiguous(memory_format=torch.channels_last)
    return out.to(dtype)
