"""Shared fixtures: an in-process CLI runner and the paths of the real samples in tests/data (see its README)."""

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
DATA = REPO / "tests" / "data"  # every file the suite reads lives in the repository
KITTI_A = DATA / "kitti_samples" / "A"
SCENEFLOW = DATA / "sceneflow_samples"
TF_BUNDLE = DATA / "tf_bundle"
NETDEF_VARIABLES = DATA / "netdef_variables"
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
def one_thread():
    """One torch thread for the test: pytest -n 2 runs two processes on two cores (2 threads each oversubscribe them:
    a tiny training run measured 68-88 s instead of 11 s)."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture
def cli():
    """``cli("splits", "--root", path)`` → CliResult(code, stdout, stderr)."""
    return run_cli


@pytest.fixture(scope="session")
def kitti_a() -> Path:
    """The real KITTI 2015 samples (2 sequences, every GT folder, the devkit eval case)."""
    return KITTI_A


@pytest.fixture(scope="session")
def sceneflow_samples() -> Path:
    """The real FlyingThings3D samples (cropped PFM disparities and PNG frames)."""
    return SCENEFLOW


# The reliability suite's figures (kills survived, inputs tried, flips detected), printed at the end of the run.
pytest_plugins = ["tests.reliability.figures"]
