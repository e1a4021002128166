"""Shared fixtures: an in-process CLI runner and the paths of the real samples in ../shared."""

from __future__ import annotations

import io
import os
from contextlib import redirect_stderr, redirect_stdout
from dataclasses import dataclass
from pathlib import Path

import pytest

# One math thread per process: pytest-xdist runs 2 workers on the 2 cores, and OpenMP teams of 2 threads per
# worker (oversubscribed) were measured 10-50x slower for small convolutions than 1 thread each.
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("DISTILL_SHARED", REPO.parent / "shared"))
KITTI_A = SHARED / "kitti_samples" / "A"
SCENEFLOW = SHARED / "sceneflow_samples"
FULL = os.environ.get("DISTILL_FULL") == "1"  # long forms of @slow tests


@dataclass
class CliResult:
    code: int
    stdout: str
    stderr: str


def run_cli(*args: str) -> CliResult:
    """Run ``distill ARGS`` in-process through the real entry point (exit codes included)."""
    from distill.cli import main

    out, err = io.StringIO(), io.StringIO()
    code = 0
    import sys

    argv = sys.argv
    sys.argv = ["distill", *map(str, args)]
    try:
        with redirect_stdout(out), redirect_stderr(err):
            main()
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else (0 if e.code is None else 1)
    finally:
        sys.argv = argv
    return CliResult(code, out.getvalue(), err.getvalue())


@pytest.fixture
def cli():
    """``cli("splits", "--root", path)`` → CliResult(code, stdout, stderr)."""
    return run_cli


@pytest.fixture(scope="session")
def kitti_a() -> Path:
    if not KITTI_A.is_dir():
        pytest.skip(f"real KITTI samples not found at {KITTI_A}")
    return KITTI_A


@pytest.fixture(scope="session")
def sceneflow_samples() -> Path:
    if not SCENEFLOW.is_dir():
        pytest.skip(f"FlyingThings3D samples not found at {SCENEFLOW}")
    return SCENEFLOW


# The reliability suite's figures (kills survived, inputs tried, flips detected), printed at the end of the run.
pytest_plugins = ["tests.reliability.figures"]
