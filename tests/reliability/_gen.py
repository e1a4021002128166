"""Shared pieces of the generate drills: a tiny tree, subprocess runs, the state of a LABELS folder."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from distill.labels.store import LabelStore
from tests.generate._tree import make_multiview

REPO = Path(__file__).resolve().parents[2]
SLOW = "tests.reliability._teacher:SlowDetTeacher"
SEQS, FRAMES, W, H, SHARD = 2, 6, 48, 32, 2  # 10 samples, 5 shards: every phase is hit several times


def tree(root: Path) -> Path:
    return make_multiview(root, seqs=SEQS, frames=FRAMES, w=W, h=H, seed=7)


def gen_args(root: Path, out: Path, *extra: str) -> list[str]:
    return ["generate", "--root", str(root), "--split", "multiview", "--teacher", SLOW, "--out", str(out),
            "--workers", "0", "--shard-size", str(SHARD), *extra]


def env(**extra: str) -> dict:
    e = {k: v for k, v in os.environ.items() if not k.startswith("DISTILL_FAULT")}
    e.update(PYTHONPATH=str(REPO), OMP_NUM_THREADS="1", **extra)
    return e


def popen(args: list[str], **env_extra: str) -> subprocess.Popen:
    """``distill ARGS`` as a real subprocess (a kill must leave exactly what a crash leaves)."""
    return subprocess.Popen([sys.executable, "-m", "distill", *args], cwd=REPO, env=env(**env_extra),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def run(args: list[str], timeout: float = 120, **env_extra: str) -> subprocess.CompletedProcess:
    p = popen(args, **env_extra)
    out, err = p.communicate(timeout=timeout)
    return subprocess.CompletedProcess(p.args, p.returncode, out, err)


def kill_after(p: subprocess.Popen, seconds: float) -> int:
    """SIGKILL ``p`` after ``seconds`` unless it ended; its return code (-9 when killed)."""
    try:
        p.wait(timeout=seconds)
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGKILL)
    p.communicate(timeout=60)
    return p.returncode


def wait_for(path: Path, timeout: float = 30) -> bool:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if path.exists():
            return True
        time.sleep(0.01)
    return False


def labels_of(out: Path) -> dict[str, dict[str, np.ndarray]]:
    """sample id -> every stored array of its Labels (ok rows only)."""
    store = LabelStore(out)
    try:
        return {sid: store.read(sid).arrays() for sid in store.ids()}
    finally:
        store.close()


def same_labels(a: dict, b: dict) -> list[str]:
    """Differences between two labels_of() results, as words (empty = bit-identical)."""
    diff = [f"ids differ: {sorted(set(a) ^ set(b))}"] if set(a) != set(b) else []
    for sid in sorted(set(a) & set(b)):
        if set(a[sid]) != set(b[sid]):
            diff.append(f"{sid}: arrays {sorted(a[sid])} vs {sorted(b[sid])}")
            continue
        for k, x in a[sid].items():
            if x.dtype != b[sid][k].dtype or not np.array_equal(x, b[sid][k], equal_nan=True):
                diff.append(f"{sid}: {k} differs")
    return diff


def leftovers(out: Path) -> list[str]:
    """What a crash left that could be mistaken for data or block the next run: temp files under a name a
    reader globs (``*.h5``, ``*.parquet``), or a lock whose holder is alive. (Dot-named temp files that a
    no-op resume did not need to clean, and a dead process's lock, which the next writer takes over, are fine.)"""
    from distill.labels.lock import LabelsLock, _alive

    bad = [str(p.relative_to(out)) for p in out.rglob("*")
           if ".tmp" in p.name and (p.suffix in (".h5", ".parquet") or not p.name.startswith("."))
           and "shards" not in p.parts]
    bad += [str(p.relative_to(out)) for p in (out / "shards").rglob("*.tmp-*")]
    holder = LabelsLock(out).holder()
    if holder is not None and _alive(int(holder.get("pid", -1))):
        bad.append(f".lock held by live pid {holder['pid']}")
    return sorted(bad)
