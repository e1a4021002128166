"""Distributed faults: `distill generate` on dask with 2 workers, a worker or the scheduler SIGKILLed mid-run.

After the fault, the same command again: verify passes, the ids are exactly the expected ones, no temp file or
lock is left, shard files = shard rows, and every array equals an uninterrupted run's (nothing lost, nothing
duplicated). A reader opened while generate appends sees a consistent snapshot: every row it lists reads,
equal to the reference, and keeps reading after the run has committed and compacted more.

The teacher sleeps 0.3 s per sample and marks each batch (tests/reliability/_teacher.py), so a kill lands in
the middle of a shard: after the first of its two samples, while the second is being labelled.
"""

from __future__ import annotations

import json
import signal
import subprocess
import time
from pathlib import Path

import psutil

from distill.generate.inspect import verify
from distill.labels.errors import DataError
from distill.labels.manifest import Manifest
from distill.labels.store import LabelStore
from distill.machine import free_port
from tests.generate._cluster import Cluster
from tests.reliability import _gen
from tests.reliability.figures import record

DELAY = "0.3"
WAIT_S = 60


def _args(root: Path, out: Path, *where: str) -> list[str]:
    args = _gen.gen_args(root, out)
    i = args.index("--workers")
    args[i:i + 2] = list(where) or ["--workers", "2"]
    return args


def _mid_shard(marks: Path, p: subprocess.Popen) -> int:
    """The pid of a worker labelling the second sample of a shard (its 2nd teacher batch), once one is."""
    t0 = time.monotonic()
    while time.monotonic() - t0 < WAIT_S:
        hits = [m.name for m in marks.iterdir() if m.name.endswith("-2")]
        if hits:
            return int(hits[0].split("-")[0])
        if p.poll() is not None:
            break
        time.sleep(0.02)
    raise AssertionError(f"no worker reached its second batch (rc {p.poll()}): {p.communicate()[1][-2000:]}")


def _descendants(pid: int) -> list[psutil.Process]:
    return psutil.Process(pid).children(recursive=True)


def _check_complete(out: Path, ref) -> None:
    """What an uninterrupted run leaves: verified, exact ids, identical arrays, no leftovers, no stray shard."""
    v = verify(out)
    assert v["ok"], v["problems"]
    got = _gen.labels_of(out)
    assert sorted(got) == sorted(ref[1]) and len(got) == _gen.SEQS * (_gen.FRAMES - 1)
    assert not _gen.same_labels(got, ref[1])
    assert not _gen.leftovers(out)
    assert len(list((out / "shards").rglob("*.h5"))) == Manifest(out).read()[1].num_rows


def _after_fault(out: Path) -> None:
    Manifest(out).read()
    v = verify(out)
    assert all("orphan shard" in p for p in v["problems"]), v["problems"]


def test_worker_killed_mid_shard_then_same_command(mv_tree, mv_reference, tmp_path):
    out, marks = tmp_path / "labels", tmp_path / "marks"
    marks.mkdir()
    args = _args(mv_tree, out)
    p = _gen.popen(args, DISTILL_TEST_TEACHER_DELAY=DELAY, DISTILL_TEST_TEACHER_MARK=str(marks))
    pid = _mid_shard(marks, p)
    assert pid in {c.pid for c in _descendants(p.pid)}  # a worker of this run, nothing else
    psutil.Process(pid).send_signal(signal.SIGKILL)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 0, err[-3000:]  # dask ran the lost shard again on a live worker
    r = _gen.run(args)
    assert r.returncode == 0 and "nothing to do" in r.stdout, r.stderr[-3000:]
    _check_complete(out, mv_reference)
    record("distributed_faults")


def test_local_scheduler_killed_mid_run_then_same_command(mv_tree, mv_reference, tmp_path):
    """The LocalCluster's scheduler lives in the generate process: killing it kills the client too, and the
    workers must not outlive it (a worker renaming a shard after the resume began would race it)."""
    out, marks = tmp_path / "labels", tmp_path / "marks"
    marks.mkdir()
    args = _args(mv_tree, out)
    p = _gen.popen(args, DISTILL_TEST_TEACHER_DELAY=DELAY, DISTILL_TEST_TEACHER_MARK=str(marks))
    _mid_shard(marks, p)
    workers = _descendants(p.pid)
    p.send_signal(signal.SIGKILL)
    p.communicate(timeout=60)
    _, alive = psutil.wait_procs(workers, timeout=20)
    assert not alive, f"workers outlived their scheduler: {[w.pid for w in alive]}"
    _after_fault(out)
    r = _gen.run(args)
    assert r.returncode == 0, r.stderr[-3000:]
    _check_complete(out, mv_reference)
    record("distributed_faults")


def _cluster(port: int, folder: Path) -> Cluster:
    """`dask scheduler` and 2 `dask worker` processes on 127.0.0.1:port whose teacher marks its batches in
    folder/marks."""
    (folder / "marks").mkdir(parents=True, exist_ok=True)
    return Cluster(port, folder, DISTILL_TEST_TEACHER_DELAY=DELAY, DISTILL_TEST_TEACHER_MARK=str(folder / "marks"))


def test_external_scheduler_killed_mid_run_then_same_command(mv_tree, mv_reference, tmp_path):
    """generate --scheduler ADDR: the scheduler dies mid-run. The run ends in one error line naming it (what arrived
    is committed, nothing else), and the same command against a new scheduler at that address completes."""
    out, port = tmp_path / "labels", free_port()
    first = _cluster(port, tmp_path / "c1").start()
    try:
        args = _args(mv_tree, out, "--scheduler", first.address)
        p = _gen.popen(args, DISTILL_TEST_TEACHER_DELAY=DELAY)
        _mid_shard(first.folder / "marks", p)
        first.scheduler.send_signal(signal.SIGKILL)
        _, err = p.communicate(timeout=120)
    finally:
        first.stop()
    lines = [ln for ln in err.splitlines() if ln.startswith("error:")]
    assert p.returncode == 1 and "Traceback" not in err, err[-3000:]
    assert len(lines) == 1 and first.address in lines[0] and str(out) in lines[0], err[-3000:]
    _after_fault(out)
    second = _cluster(port, tmp_path / "c2").start()
    try:
        r = _gen.run(args)
    finally:
        second.stop()
    assert r.returncode == 0, r.stderr[-3000:]
    _check_complete(out, mv_reference)
    record("distributed_faults")


def test_reader_sees_consistent_snapshots_while_generate_appends(mv_tree, mv_reference, tmp_path):
    """LabelStore opened over and over while a 2-worker generate commits and compacts: each open lists only rows
    whose labels read and equal the reference; a store opened early still reads all its rows at the end."""
    out = tmp_path / "labels"
    p = _gen.popen(_args(mv_tree, out), DISTILL_TEST_TEACHER_DELAY="0.1")
    ref, opens, early = mv_reference[1], 0, None
    try:
        while p.poll() is None or opens == 0:
            if not (out / "manifest").is_dir():
                time.sleep(0.01)
                continue
            try:
                store = LabelStore(out)
            except DataError as e:
                if "not a labels folder" in str(e) or "no manifest" in str(e):
                    continue
                raise
            ids = store.ids()
            assert set(ids) <= set(ref)
            for sid in ids:
                assert not _gen.same_labels({sid: store.read(sid).arrays()}, {sid: ref[sid]})
            opens += 1
            if early is None and 0 < len(ids) < len(ref):
                early = store
            else:
                store.close()
    finally:
        _, err = p.communicate(timeout=120)
    assert p.returncode == 0, err[-3000:]
    assert early is not None, "no snapshot caught the run half-way"
    for sid in early.ids():  # compaction and orphan removal never touch a committed shard
        assert not _gen.same_labels({sid: early.read(sid).arrays()}, {sid: ref[sid]})
    _check_complete(out, mv_reference)
    record("reader_snapshots", opens)


def test_manifest_read_survives_a_compaction_under_it(mv_reference, tmp_path, monkeypatch):
    """The race the drill above can only hit by chance, made certain: a compaction removes the fragments (and the
    older generation) that a read has just listed. The read reads again and sees the new generation."""
    import shutil

    import distill.labels.manifest as mm

    out = shutil.copytree(mv_reference[0], tmp_path / "labels")
    m = Manifest(out)
    samples, shards = m.read()
    rows = samples.to_pylist()[:2]
    m.commit([{k: v for k, v in r.items() if k != "committed_at"} for r in rows], name="again")
    real, fired = mm.pq.read_table, []

    def compact_first(path, *a, **kw):
        if not fired:
            fired.append(path)
            Manifest(out).compact()  # what a writer does between this read's listing and its reading
        return real(path, *a, **kw)

    monkeypatch.setattr(mm.pq, "read_table", compact_first)
    again, _ = Manifest(out).read()
    assert fired and again.num_rows == samples.num_rows
    assert json.loads((out / "manifest" / "CURRENT").read_text())["generation"] >= 2
    record("reader_snapshots")
