"""benchmarks/compile_repro.py: with torch 2.14.1's inductor fix the compiled unfold backward is exact at 2 threads;
benchmarks/bench_compile.py refuses unknown arms."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import FULL

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
@pytest.mark.skipif(not FULL, reason="compiles inductor kernels for a minute or more; DISTILL_FULL=1 runs it")
@pytest.mark.skipif(shutil.which("g++") is None and shutil.which("c++") is None, reason="inductor needs a C++ compiler")
def test_patched_inductor_gives_the_eager_gradient_at_two_threads():
    # its own process: the fix and the caches it turns off stay out of the test session
    run = subprocess.run([sys.executable, str(ROOT / "benchmarks/compile_repro.py"), "--patch", "--threads", "2"],
                         capture_output=True, text=True, timeout=900, cwd=ROOT)
    assert run.returncode == 0, run.stdout + run.stderr[-2000:]
    assert "forward max |diff| 0, grad max |diff| 0" in run.stdout


def test_bench_compile_refuses_an_unknown_arm():
    run = subprocess.run([sys.executable, str(ROOT / "benchmarks/bench_compile.py"), "--arms", "eager,jit"],
                         capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert run.returncode == 2
    assert run.stderr.strip().splitlines() == [
        "error: --arms / --precisions: unknown ['jit']; arms are ('eager', 'model', 'regions'), precisions fp32, bf16"]
