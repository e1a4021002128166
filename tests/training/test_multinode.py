"""Multi-node training on one machine: two torchrun agents (`--nnodes 2 --nproc_per_node 1`, c10d rendezvous, gloo),
each a "node" of one rank, train the tiny student on a synthetic GT label set into one run folder (the shared file
system of a cluster). One node (its agent and its rank) is SIGKILLed mid-run; the surviving rank ends with one
error line, and both nodes started again with --resume finish the run: the same step count, a valid export, and
weights bit-identical to an uninterrupted 2-node run (the data order and the augmentation are functions of (seed,
stage, step), and gloo's allreduce of 2 ranks on CPU is deterministic).

Also: ranks that read different resume states (a node that sees another run folder) are refused on every rank.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest
import torch

from distill.machine import free_port
from distill.student.checkpoint import load_checkpoint, read_checkpoint
from distill.training.curves import CURVE, read_curve
from tests.conftest import REPO, run_cli

STEPS = 6
CONFIG = (f"[train]\nsteps = {STEPS}\nbatch = 1\ncrop = [128, 64]\npad_to = [128, 64]\n"
          "[loop]\nckpt_every = 2\nlog_every = 1\nval_every = 1000\n")  # validation at the start and the end only
WAIT_S = 90


@pytest.fixture(scope="module")
def gt_set(tmp_path_factory):
    from distill.synth import SynthConfig, generate_tree

    base = tmp_path_factory.mktemp("multinode")
    root = generate_tree(base / "kitti", SynthConfig(sequences=3, width=128, height=64, seed=1, frames=12))
    r = run_cli("generate", "--root", root, "--split", "training", "--teacher", "gt", "--out", base / "gt",
                "--workers", "0")
    assert r.code == 0, r.stderr
    (base / "cfg.toml").write_text(CONFIG)
    return root, base / "gt", base / "cfg.toml"


def _node(gt_set, out: Path, port: int, *extra: str) -> subprocess.Popen:
    """One torchrun agent ("node") of a 2-node job whose rendezvous is at 127.0.0.1:port."""
    root, gt, cfg = gt_set
    torchrun = str(Path(sys.executable).parent / "torchrun")
    args = [torchrun, "--nnodes", "2", "--nproc_per_node", "1", "--rdzv_backend", "c10d",
            "--rdzv_endpoint", f"127.0.0.1:{port}", "--rdzv_id", "distill-test", "-m", "distill", "train",
            "--schedule", "gt", "--preset", "smoke", "--variant", "tiny", "--root", str(root), "--gt-labels",
            str(gt), "--config", str(cfg), "--out", str(out), "--workers", "0", "--seed", "5", *extra]
    env = {k: v for k, v in os.environ.items() if not k.startswith("DISTILL_FAULT")}
    env.update(PYTHONPATH=str(REPO), OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    return subprocess.Popen(args, cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def _kill_node(p: subprocess.Popen) -> None:
    """SIGKILL a node: the agent's process group and its ranks (torchrun starts each rank in a session of its own)."""
    procs = [psutil.Process(p.pid), *psutil.Process(p.pid).children(recursive=True)]
    for q in procs:
        try:
            os.killpg(q.pid, signal.SIGKILL) if q.pid == p.pid else q.send_signal(signal.SIGKILL)
        except (ProcessLookupError, psutil.NoSuchProcess):
            pass


def _job(gt_set, out: Path, *extra: str, kill_when=None) -> list[tuple[int, str]]:
    """Run both nodes to their end; (return code, stderr) per node. ``kill_when()`` true: SIGKILL node 1."""
    port = free_port()
    nodes = [_node(gt_set, out, port, *extra), _node(gt_set, out, port, *extra)]
    try:
        if kill_when is not None:
            t0 = time.monotonic()
            while not kill_when():
                assert time.monotonic() - t0 < WAIT_S and all(n.poll() is None for n in nodes), "no kill point"
                time.sleep(0.01)
            _kill_node(nodes[1])
        errs = [n.communicate(timeout=WAIT_S)[1] for n in nodes]
        return [(n.returncode, e) for n, e in zip(nodes, errs, strict=True)]
    finally:
        for n in nodes:
            if n.poll() is None:
                _kill_node(n)
                n.communicate()


def _weights(run: Path) -> dict:
    return read_checkpoint(run / "stage0_gt.pt")["model"]


@pytest.mark.slow
def test_two_nodes_one_killed_then_resumed_equals_an_uninterrupted_run(gt_set, tmp_path):
    ref = tmp_path / "ref"
    for rc, err in _job(gt_set, ref):
        assert rc == 0, err[-3000:]

    run = tmp_path / "run"
    (rc0, err0), (rc1, _) = _job(gt_set, run, kill_when=lambda: (run / "state.pt").exists())
    assert rc1 == -signal.SIGKILL and rc0 != 0
    state = read_checkpoint(run / "state.pt")["trainer_state"]
    assert state["stage"] == 0 and 2 <= state["step"] < STEPS and not list(run.glob("stage0_gt.*")), state
    # the surviving rank's one line (torchrun's agent adds its own report of the failed job)
    lines = [ln for ln in err0.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "lost a peer mid-run" in lines[0] and "--resume" in lines[0], err0[-3000:]
    assert "Traceback" not in err0.split("error:")[0], err0[-3000:]  # no traceback of ours before it

    for rc, err in _job(gt_set, run, "--resume"):
        assert rc == 0, err[-3000:]
    state = read_checkpoint(run / "state.pt")["trainer_state"]
    assert (state["stage"], state["step"], state["done"]) == (1, 0, ["gt"])
    export = read_checkpoint(run / "stage0_gt.pt")
    assert export["provenance"]["steps"] == STEPS
    model, _ = load_checkpoint(run / "stage0_gt.safetensors")  # the other export reads back too
    assert sum(p.numel() for p in model.parameters()) > 0
    assert read_curve(run / CURVE) == read_curve(ref / CURVE)  # the same validation scores, step 0 and the end
    a, b = _weights(ref), _weights(run)
    assert a.keys() == b.keys()
    assert not [k for k in a if not torch.equal(a[k], b[k])]


def _rank(rank: int, port: int, dirs: list[str], out: str) -> None:
    os.environ.update(RANK=str(rank), LOCAL_RANK=str(rank), WORLD_SIZE="2", MASTER_ADDR="127.0.0.1",
                      MASTER_PORT=str(port))
    torch.set_num_threads(1)
    import torch.distributed as dist

    from distill.labels.errors import DataError
    from distill.training.run import _init_distributed
    from tests.training.test_ddp import STAGES, _model

    _init_distributed("cpu")
    try:
        from distill.training.loop import train

        train(_model(), STAGES, lambda si, st: None, dirs[rank], resume=True)
        msg = "trained"
    except DataError as e:
        msg = str(e)
    finally:
        dist.destroy_process_group()
    Path(out, f"rank{rank}.txt").write_text(msg)


def test_ranks_that_read_different_resume_states_are_refused(tmp_path):
    """Rank 0's node sees a run at stage 0 step 2, rank 1's node another (empty) folder: both ranks refuse, naming
    what each read, before any step (a rank starting over would run 2 more steps than the other and hang it)."""
    import torch.multiprocessing as mp

    from distill.training.loop import STATE, save_state
    from tests.training.test_ddp import _model

    a, b = tmp_path / "node0", tmp_path / "node1"
    a.mkdir()
    model = _model()
    save_state(a / STATE, model, torch.optim.Adam(model.parameters()), 0, 2, {})
    mp.spawn(_rank, args=(free_port(), [str(a), str(b)], str(tmp_path)), nprocs=2, join=True)
    for r, folder in enumerate((a, b)):
        msg = (tmp_path / f"rank{r}.txt").read_text()
        assert msg.startswith(f"{folder / STATE}: the ranks read different resume states"), msg
        assert "rank 0: stage 0 step 2, rank 1: no state" in msg and "shared file system" in msg, msg
    assert not (b / STATE).exists()
