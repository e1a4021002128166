"""What machine a result came from: every benchmark's JSON and every reproduce results.json carry this."""

from __future__ import annotations

import os
import platform
import socket

from distill.labels.errors import ConfigError


def machine() -> dict:
    """CPU model, cores, memory, Python, torch (if installed) and GPU (if any)."""
    info: dict = {
        "host": socket.gethostname(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "cpu_count": os.cpu_count(),
        "cpu_model": _cpu_model(),
        "cpu_features": cpu_features(),
        "mem_gib": _mem_gib(),
    }
    try:
        import torch

        info["torch"] = torch.__version__
        info["torch_threads"] = torch.get_num_threads()
        info["cuda"] = torch.cuda.get_device_name(0) if torch.cuda.is_available() else None
    except ImportError:
        pass
    return info


def memory_bytes() -> int | None:
    """This machine's physical memory in bytes (os.sysconf), None where the system does not say."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on now (a rendezvous for DDP ranks or a dask scheduler)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor()


def _mem_gib() -> float | None:
    try:
        with open("/proc/meminfo") as f:
            kb = int(f.readline().split()[1])
        return round(kb / 2**20, 1)
    except (OSError, ValueError, IndexError):
        return None


# the instruction sets a CPU figure depends on: bf16 arithmetic pays only where the CPU has it natively
# (avx512_bf16, AMX); on AVX2-only CPUs bf16 autocast runs 6-10x slower than fp32
FEATURES = ("avx2", "fma", "avx512f", "avx512_bf16", "amx_tile", "amx_bf16")


def cpu_features() -> list[str]:
    """Which of :data:`FEATURES` this CPU has (from /proc/cpuinfo's flags; [] where unreadable)."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    flags = set(line.split(":", 1)[1].split())
                    return [x for x in FEATURES if x in flags]
    except OSError:
        pass
    return []


def native_bf16(features: list[str] | None = None) -> bool:
    """True where the CPU multiplies bf16 natively: AVX-512 bf16 dot products (``avx512_bf16``) or AMX tiles
    (``amx_bf16``). ``features``: :func:`cpu_features` unless given."""
    has = features if features is not None else cpu_features()
    return "avx512_bf16" in has or "amx_bf16" in has


PRECISIONS = ("auto", "fp32", "bf16")  # a training run's arithmetic ([loop] precision, distill train --precision)


def train_precision(requested: str, device: str, features: list[str] | None = None) -> tuple[str, str]:
    """(precision, why) for a training run: ``auto`` is bf16 autocast on a CPU with native bf16
    (:func:`native_bf16`), where a step is faster and its loss and gradients stay within the tolerance
    docs/speed.md states, and fp32 everywhere else: 6-10x slower than fp32 on AVX2-only CPUs, and not measured
    on GPUs, where fp32 is what the official code trains in. ``features``: :func:`cpu_features` unless given."""
    if requested not in PRECISIONS:
        raise ConfigError(f"precision must be one of {', '.join(PRECISIONS)}, got {requested!r}")
    if requested != "auto":
        return requested, "as asked"
    if not device.startswith("cpu"):
        return "fp32", f"auto: fp32 on {device} (bf16 training is not measured there)"
    if native_bf16(features):
        return "bf16", "auto: this CPU has native bf16 (avx512_bf16 or AMX), where bf16 autocast pays"
    return "fp32", "auto: this CPU has no native bf16 (avx512_bf16 or AMX), where bf16 autocast is slower than fp32"
