"""The OS says no to train (checkpoints, curves), predict (PNGs), synth and demo (a synthetic tree): one
``error:`` line naming the path and the reason, exit 1, and the rerun with the room back finishes like a clean run."""

from __future__ import annotations

import hashlib

import pytest
import torch

from distill.student.checkpoint import read_checkpoint
from tests.reliability._osfault import one_error, point, resize, run, tmpfs
from tests.reliability.figures import record

CONFIG = "[train]\nsteps = 4\nbatch = 1\ncrop = [128, 64]\npad_to = [128, 64]\n[loop]\nckpt_every = 2\nlog_every = 1\n"
SYNTH = ["--preset", "test", "--num-sequences", "1", "--width", "96", "--height", "48", "--frames", "12"]


def _counted(line: str, fault: str) -> None:
    record("os_faults")
    record(f"os point: {point(line)} / {fault}")


def _files(root) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def gt_tree(tmp_path_factory):
    from distill.synth import SynthConfig, generate_tree

    base = tmp_path_factory.mktemp("train")
    root = generate_tree(base / "kitti", SynthConfig(sequences=3, width=128, height=64, seed=1, frames=12))
    gt = base / "gt"
    r = run(["generate", "--root", root, "--split", "training", "--teacher", "gt", "--out", gt, "--workers", "0"])
    assert r.returncode == 0, r.stderr
    (base / "cfg.toml").write_text(CONFIG)
    return root, gt, base / "cfg.toml"


def _train(gt_tree, out, *extra):
    root, gt, cfg = gt_tree
    return ["train", "--schedule", "gt", "--preset", "smoke", "--variant", "tiny", "--root", root, "--gt-labels", gt,
            "--config", cfg, "--out", out, "--workers", "0", "--seed", "5", *extra]


@pytest.fixture(scope="module")
def train_reference(gt_tree, tmp_path_factory):
    out = tmp_path_factory.mktemp("train_ref") / "run"
    r = run(_train(gt_tree, out))
    assert r.returncode == 0, r.stderr[-3000:]
    return read_checkpoint(out / "stage0_gt.pt")["model"]


def _same_weights(out, reference) -> None:
    got = read_checkpoint(out / "stage0_gt.pt")["model"]
    assert got.keys() == reference.keys()
    assert not [k for k in got if not torch.equal(got[k], reference[k])]


@pytest.mark.slow
def test_train_disk_full_then_resume(gt_tree, train_reference, tmp_path):
    with tmpfs(tmp_path / "fs", "12m") as fs:
        out = fs / "run"
        line = one_error(run(_train(gt_tree, out)), out, "ENOSPC")
        assert not list(out.rglob(".*.tmp-*"))
        resize(fs, "512m")
        r = run(_train(gt_tree, out, "--resume"))
        assert r.returncode == 0, r.stderr[-3000:]
        _same_weights(out, train_reference)
        _counted(line, "ENOSPC")


@pytest.mark.slow
def test_train_file_size_limit_then_resume(gt_tree, train_reference, tmp_path):
    out = tmp_path / "run"
    line = one_error(run(_train(gt_tree, out), fsize=2_000_000), out, "EFBIG")
    assert not list(out.rglob(".*.tmp-*"))
    r = run(_train(gt_tree, out, "--resume"))
    assert r.returncode == 0, r.stderr[-3000:]
    _same_weights(out, train_reference)
    _counted(line, "EFBIG")


def test_train_out_name_too_long(gt_tree, tmp_path):
    out = tmp_path / ("n" * 300) / "run"
    _counted(one_error(run(_train(gt_tree, out)), tmp_path, "ENAMETOOLONG"), "ENAMETOOLONG")


def test_predict_disk_full_then_rerun(gt_tree, tmp_path):
    from distill.student import build_student
    from distill.student.checkpoint import save_checkpoint

    root = gt_tree[0]
    torch.manual_seed(0)
    ckpt = save_checkpoint(tmp_path / "tiny.pt", build_student("tiny"), provenance={"schedule": "test"})
    args = ["predict", "--checkpoint", ckpt, "--root", root, "--split", "training"]
    ref = tmp_path / "ref"
    assert run([*args, "--out", ref]).returncode == 0
    with tmpfs(tmp_path / "fs", "16k") as fs:
        out = fs / "pred"
        line = one_error(run([*args, "--out", out]), out, "ENOSPC")
        assert not list(out.rglob(".*.tmp-*"))
        resize(fs, "16m")
        r = run([*args, "--out", out])
        assert r.returncode == 0, r.stderr[-3000:]
        assert _files(out) == _files(ref)
        _counted(line, "ENOSPC")


@pytest.mark.parametrize("size", ["8k", "64k"])
def test_synth_disk_full_then_rerun(tmp_path, size):
    ref = tmp_path / "ref"
    assert run(["synth", ref, *SYNTH]).returncode == 0
    with tmpfs(tmp_path / "fs", size) as fs:
        out = fs / "t"
        line = one_error(run(["synth", out, *SYNTH]), out, "ENOSPC")
        assert not list(out.rglob(".*.tmp-*"))
        resize(fs, "16m")
        r = run(["synth", out, *SYNTH])
        assert r.returncode == 0, r.stderr[-3000:]
        assert _files(out) == _files(ref)
        _counted(line, "ENOSPC")


def test_demo_disk_full(tmp_path):
    with tmpfs(tmp_path / "fs", "64k") as fs:
        out = fs / "demo"
        line = one_error(run(["demo", out], timeout=120), out, "ENOSPC")
        assert not list(out.rglob(".*.tmp-*"))
        _counted(line, "ENOSPC")
