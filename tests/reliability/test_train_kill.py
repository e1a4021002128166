"""SIGKILL `distill train` (a real subprocess) mid-stage, resume with --resume: final weights bit-identical to an
uninterrupted run with the same seed (tiny variant, smoke preset, a few steps on a synthetic tree)."""

from __future__ import annotations

import pytest
import torch

from distill.student.checkpoint import read_checkpoint
from tests.conftest import FULL
from tests.reliability import _gen
from tests.reliability.figures import record

KILL_AT = ["train-step@3", "train-step@5"] if FULL else ["train-step@3"]
CONFIG = "[train]\nsteps = 6\nbatch = 1\ncrop = [128, 64]\npad_to = [128, 64]\n[loop]\nckpt_every = 2\nlog_every = 1\n"


@pytest.fixture(scope="module")
def gt_tree(tmp_path_factory, cli_module):
    from distill.synth import SynthConfig, generate_tree

    base = tmp_path_factory.mktemp("train")
    root = generate_tree(base / "kitti", SynthConfig(sequences=3, width=128, height=64, seed=1, frames=12))
    gt = base / "gt"
    r = cli_module("generate", "--root", root, "--split", "training", "--teacher", "gt", "--out", gt, "--workers", "0")
    assert r.code == 0, r.stderr
    (base / "cfg.toml").write_text(CONFIG)
    return root, gt, base / "cfg.toml"


@pytest.fixture(scope="module")
def cli_module():
    from tests.conftest import run_cli

    return run_cli


def _train_args(root, gt, cfg, out, *extra):
    return ["train", "--schedule", "gt", "--preset", "smoke", "--variant", "tiny", "--root", str(root),
            "--gt-labels", str(gt), "--config", str(cfg), "--out", str(out), "--workers", "0", "--seed", "5", *extra]


def _weights(run) -> dict:
    """The stage export's weights."""
    return read_checkpoint(run / "stage0_gt.pt")["model"]


@pytest.mark.slow
@pytest.mark.parametrize("point", KILL_AT)
def test_kill_train_mid_stage_then_resume_gives_identical_weights(gt_tree, tmp_path, point):
    root, gt, cfg = gt_tree
    ref = tmp_path / "ref"
    r = _gen.run(_train_args(root, gt, cfg, ref), timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    run = tmp_path / "run"
    k = _gen.run(_train_args(root, gt, cfg, run), timeout=300, DISTILL_FAULT_POINT=point)
    assert k.returncode == -9, (k.returncode, k.stderr[-3000:])
    assert (run / "state.pt").exists() and not list(run.glob("stage*_*.*"))  # killed mid-stage
    r = _gen.run(_train_args(root, gt, cfg, run, "--resume"), timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    a, b = _weights(ref), _weights(run)
    assert a.keys() == b.keys()
    diff = [k for k in a if not torch.equal(a[k], b[k])]
    assert not diff, diff[:5]
    record("train_kills")
