"""`distill generate --scheduler ADDR` against a dask cluster of separate processes (`dask scheduler`, 2 `dask worker`),
as on a cluster: one worker process SIGKILLed mid-shard, then the scheduler SIGKILLed mid-shard and restarted
(with new workers, as a batch system would start them) at the same address, and the same command again.

The end state must be what one local run (--workers 0) leaves: a verified label set whose arrays are bit-identical
and whose manifest rows hold the same values (only where and when each sample ran may differ), with nothing that
was cut short listed as done. The teacher sleeps 0.3 s per sample and marks each batch (tests/reliability/_teacher.py),
so both kills land between the two samples of a shard.
"""

from __future__ import annotations

import os
import signal

from distill.generate.inspect import verify
from distill.labels.errors import DataError
from distill.labels.manifest import Manifest
from distill.machine import free_port
from distill.synth import SynthConfig, generate_tree
from tests.generate._cluster import Cluster, wait_until
from tests.reliability import _gen

SLOW = "tests.reliability._teacher:SlowDetTeacher"
DELAY = "0.3"
# where and when a sample was labelled: the only manifest values a cluster run may hold differently
RUN_COLUMNS = {"worker", "seconds_teacher", "seconds_total", "committed_at"}


def _args(root, out, *where: str) -> list[str]:
    return ["generate", "--root", str(root), "--split", "multiview", "--teacher", SLOW, "--out", str(out),
            "--shard-size", "2", *where]


def _marks(folder) -> dict[str, tuple[int, int]]:
    """name -> (pid, n) of every batch mark: process pid started its n-th teacher batch."""
    out = {}
    for m in folder.iterdir():
        pid, _, n = m.name.partition("-")
        out[m.name] = (int(pid), int(n))
    return out


def _mid_shard(folder, seen=frozenset(), not_pid: int | None = None) -> int | None:
    """The pid of a worker labelling the second sample of a 2-sample shard (an even batch count, batch size 1), from
    a mark not in ``seen`` and not of ``not_pid``; None while there is none."""
    for name, (pid, n) in _marks(folder).items():
        if name not in seen and n % 2 == 0 and pid != not_pid:
            return pid
    return None


def _committed(out) -> int:
    """How many shards the run has committed so far (a reader's view, as the manifest allows while it is written)."""
    try:
        return Manifest(out).read()[1].num_rows
    except (DataError, OSError):  # no manifest yet
        return 0


def _table(out) -> tuple[list[dict], list[dict]]:
    samples, shards = Manifest(out).read()
    rows = sorted(({k: v for k, v in r.items() if k not in RUN_COLUMNS} for r in samples.to_pylist()),
                  key=lambda r: r["sample_id"])
    return rows, sorted(({k: v for k, v in r.items() if k not in RUN_COLUMNS} for r in shards.to_pylist()),
                        key=lambda r: r["shard"])


def test_cluster_worker_lost_mid_shard_and_scheduler_restarted(cli, tmp_path):
    # 1 sequence × 12 pairs: 6 shards of 2 samples
    root = generate_tree(tmp_path / "kitti", SynthConfig(sequences=1, width=64, height=32, seed=4, frames=13))
    local = tmp_path / "local"
    r = cli(*_args(root, local, "--workers", "0"))
    assert r.code == 0, r.stderr
    ref_rows, ref_shards = _table(local)
    assert len(ref_rows) == 12 and len(ref_shards) == 6

    out, port, marks = tmp_path / "labels", free_port(), tmp_path / "marks"
    marks.mkdir()
    first, p = Cluster(port, tmp_path / "c1", DISTILL_TEST_TEACHER_DELAY=DELAY,
                       DISTILL_TEST_TEACHER_MARK=str(marks)), None
    try:
        first.start()
        p = _gen.popen(_args(root, out, "--scheduler", first.address))
        victim = wait_until(lambda: _mid_shard(marks), what="a worker labelling a shard's second sample")
        os.kill(victim, signal.SIGKILL)  # the worker process; its nanny starts a new one
        # a shard committed after the loss, then the scheduler dies while a worker is half-way through another
        wait_until(lambda: _committed(out) >= 1, what="a shard committed after the worker was lost")
        seen = frozenset(_marks(marks))
        wait_until(lambda: _mid_shard(marks, seen, not_pid=victim), what="a second shard under way")
        first.kill_scheduler()
        _, err = p.communicate(timeout=60)
    finally:
        if p is not None and p.poll() is None:
            p.kill()
            p.communicate()
        first.stop()
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert p.returncode == 1 and "Traceback" not in err, err[-3000:]
    assert len(lines) == 1 and first.address in lines[0] and "run the same command again" in lines[0], err[-3000:]

    # nothing cut short is taken for finished: every row listed ok reads back equal to the local run's, and the
    # only problems verify sees are shards written after the scheduler was gone (orphans, which the rerun removes)
    rows, _ = _table(out)
    done = {r["sample_id"] for r in rows if r["status"] == "ok"}
    assert rows and all(r["status"] == "ok" for r in rows) and len(done) < 12, rows
    ref_labels, got = _gen.labels_of(local), _gen.labels_of(out)
    assert set(got) == done and not _gen.same_labels(got, {k: ref_labels[k] for k in done})
    v = verify(out)
    assert all("orphan shard" in x for x in v["problems"]), v["problems"]

    second = Cluster(port, tmp_path / "c2")  # the same address, as a restarted scheduler job would take
    try:
        second.start()
        r2 = _gen.run(_args(root, out, "--scheduler", second.address), timeout=120)
    finally:
        second.stop()
    assert r2.returncode == 0, r2.stderr[-3000:]
    v = verify(out)
    assert v["ok"], v["problems"]
    assert not _gen.same_labels(_gen.labels_of(out), ref_labels)
    rows, shards = _table(out)
    assert rows == ref_rows
    assert shards == ref_shards  # the shard files too, sha256 included: the same bytes as the local run's
    assert not _gen.leftovers(out)
    assert len(list((out / "shards").rglob("*.h5"))) == len(shards)


def test_a_worker_with_other_teacher_weights_labels_nothing(cli, tmp_path, monkeypatch):
    """The client records the teacher's provenance (weights sha256, config hash) and every worker builds its own
    teacher from its own files: a worker whose teacher differs (here: its weights' sha256) fails its tasks with one
    reason per sample instead of committing labels of other weights under the client's provenance."""
    from dataclasses import replace

    import distill.generate.run as run_mod

    root = generate_tree(tmp_path / "kitti", SynthConfig(sequences=1, width=64, height=32, seed=4, frames=12))
    real = run_mod.provenance
    monkeypatch.setattr(run_mod, "provenance", lambda cfg: replace(real(cfg), weights_sha256="ab" * 32))
    out = tmp_path / "labels"
    r = cli(*_args(root, out, "--workers", "0"))
    assert r.code == 3, r.stderr
    rows, _ = _table(out)
    assert len(rows) == 11 and all(x["status"] == "failed" and x["shard"] is None for x in rows)
    assert all("builds tests.reliability._teacher:SlowDetTeacher with another weights sha256 None (client: abab"
               in x["error"] for x in rows), rows[0]["error"]
    assert not list(out.rglob("*.h5"))
