"""SIGKILL `distill generate` (a real subprocess) at named fault points and at random moments, then resume.

After every kill: the manifest still reads, and the only thing verify may find is an orphan shard (a shard
renamed into place whose commit never happened). After the resume: verify passes, the ids are exactly the
expected ones, no temp file or lock is left, and the labels are bit-identical to an uninterrupted run.
"""

from __future__ import annotations

import random

import pytest

from distill.generate.inspect import verify
from distill.labels.manifest import Manifest
from tests.conftest import FULL
from tests.reliability import _gen
from tests.reliability.figures import record

# 10 samples in 5 shards of 2: teacher and shard-write are passed 10 times, shard-renamed and commit 5 times,
# parquet-write 12 times (2 fragments per task, then the 2 compacted tables), compact and compact-current once.
POINTS = ["teacher@1", "teacher@10", "shard-write@1", "shard-write@9", "shard-renamed@1", "shard-renamed@5",
          "commit@1", "parquet-write@2", "parquet-write@7", "parquet-write@11", "compact@1", "compact-current@1"]
if FULL:
    POINTS += ["teacher@6", "shard-write@4", "shard-renamed@3", "commit@4", "parquet-write@1", "parquet-write@12"]
# a kill, then a kill of the resume at another point, then the final resume
CHAINS = [("shard-renamed@2", "commit@1"), ("teacher@3", "shard-write@1"), ("commit@5", "compact-current@1")]
N_RANDOM = 12 if FULL else 3


def _after_kill(out) -> None:
    """What a crash may leave: a readable manifest whose rows all hold; at most unreferenced (orphan) shards."""
    Manifest(out).read()
    v = verify(out)
    assert all("orphan shard" in p for p in v["problems"]), v["problems"]


def _resume_and_check(cli, root, out, ref) -> None:
    r = cli(*_gen.gen_args(root, out))
    assert r.code == 0, r.stderr
    v = verify(out)
    assert v["ok"], v["problems"]
    got = _gen.labels_of(out)
    assert sorted(got) == sorted(ref[1]) and len(got) == _gen.SEQS * (_gen.FRAMES - 1)
    assert not _gen.same_labels(got, ref[1])
    assert not _gen.leftovers(out)
    n_files = len(list((out / "shards").rglob("*.h5")))
    assert n_files == Manifest(out).read()[1].num_rows
    if FULL:
        assert "nothing to do" in cli(*_gen.gen_args(root, out)).stdout


def _kill_at(root, out, point: str) -> None:
    p = _gen.run(_gen.gen_args(root, out), DISTILL_FAULT_POINT=point)
    assert p.returncode == -9, f"{point} not reached (rc {p.returncode}): {p.stderr[-2000:]}"
    _after_kill(out)


@pytest.mark.parametrize("point", POINTS)
def test_kill_at_fault_point_then_resume(cli, mv_tree, mv_reference, tmp_path, point):
    out = tmp_path / "labels"
    _kill_at(mv_tree, out, point)
    _resume_and_check(cli, mv_tree, out, mv_reference)
    record("kills")
    record("kill_points")


@pytest.mark.parametrize("chain", CHAINS, ids=["+".join(c) for c in CHAINS])
def test_kill_the_resume_too(cli, mv_tree, mv_reference, tmp_path, chain):
    out = tmp_path / "labels"
    for point in chain:
        _kill_at(mv_tree, out, point)
    _resume_and_check(cli, mv_tree, out, mv_reference)
    record("kills", len(chain))
    record("kill_points", len(chain))


@pytest.mark.slow
@pytest.mark.parametrize("k", range(N_RANDOM))
def test_kill_at_random_moment_then_resume(cli, mv_tree, mv_reference, tmp_path, k):
    """The teacher sleeps 0.1 s per sample (1 s of work); the kill lands 0-0.9 s after the lock is taken."""
    out = tmp_path / "labels"
    delay = random.Random(1000 + k).uniform(0.0, 0.9)
    p = _gen.popen(_gen.gen_args(mv_tree, out), DISTILL_TEST_TEACHER_DELAY="0.1")
    assert _gen.wait_for(out / ".lock"), p.communicate()[1][-2000:]
    rc = _gen.kill_after(p, delay)
    assert rc == -9, f"finished before the kill at {delay:.2f} s (rc {rc})"
    _after_kill(out)
    _resume_and_check(cli, mv_tree, out, mv_reference)
    record("kills")
    record("kill_random")
