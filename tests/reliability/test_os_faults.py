"""The OS says no: a full disk (a small tmpfs), a file-size limit (RLIMIT_FSIZE), a name too long, a read-only
folder, a protected path. Each command answers with one ``error: PATH: reason (ECODE)`` line and exit 1 (2 where
the --out pre-check refuses before any work), no traceback, and leaves a state that the same command, rerun with
the room back, finishes into the result of a clean run."""

from __future__ import annotations

import errno

import pytest

from distill.labels.atomic import write_bytes_atomic
from distill.labels.errors import WriteError
from distill.labels.store import LabelStore
from tests.reliability import _gen
from tests.reliability._osfault import one_error, point, read_only, resize, run, tmpfs
from tests.reliability.figures import record


def _counted(line: str, fault: str, where: str | None = None) -> None:
    record("os_faults")
    record(f"os point: {where or point(line)} / {fault}")


def _rows(out) -> tuple[int, int]:
    store = LabelStore(out)
    try:
        return len(store), store.shards().num_rows
    finally:
        store.close()


def _finished_like(out, reference, shards: bool = True) -> None:
    """``out`` verifies and holds the labels of the clean run ``reference`` (rows, shard rows, arrays)."""
    ref_dir, ref_labels = reference
    assert run(["manifest", "verify", out]).returncode == 0
    assert _rows(out)[:1 + shards] == _rows(ref_dir)[:1 + shards]
    assert not _gen.same_labels(_gen.labels_of(out), ref_labels)
    assert not _gen.leftovers(out)


def test_refused_atomic_write_keeps_the_old_file_and_no_temp(tmp_path):
    with tmpfs(tmp_path / "fs", "64k") as fs:
        target = fs / "data.bin"
        write_bytes_atomic(target, b"old")
        with pytest.raises(WriteError) as e:
            write_bytes_atomic(target, b"x" * 200_000)
        assert e.value.path == target and e.value.reason == "No space left on device (ENOSPC)"
        assert target.read_bytes() == b"old" and [p.name for p in fs.iterdir()] == ["data.bin"]
        _counted(f"error: {e.value}", "ENOSPC", "atomic write")


@pytest.mark.parametrize("size", ["16k", "200k", "260k"])  # the first shard, a later fragment, a later one
def test_generate_disk_full_then_resume(mv_tree, mv_reference, tmp_path, size):
    with tmpfs(tmp_path / "fs", size) as fs:
        out = fs / "labels"
        line = one_error(run(_gen.gen_args(mv_tree, out)), out, "ENOSPC")
        assert not _gen.leftovers(out)
        if (out / "manifest" / "CURRENT").exists():
            assert run(["manifest", "verify", out]).returncode in (0, 1)  # a partial set: readable, never torn
        resize(fs, "16m")
        r = run(_gen.gen_args(mv_tree, out))
        assert r.returncode == 0, r.stderr[-3000:]
        _finished_like(out, mv_reference)
        _counted(line, "ENOSPC")


def test_generate_file_size_limit_then_resume(mv_tree, mv_reference, tmp_path):
    out = tmp_path / "labels"
    r = run(_gen.gen_args(mv_tree, out), fsize=16_000)  # below a shard's size: SIGXFSZ would kill the process
    line = one_error(r, out, "EFBIG")
    assert not _gen.leftovers(out)
    r = run(_gen.gen_args(mv_tree, out))
    assert r.returncode == 0, r.stderr[-3000:]
    _finished_like(out, mv_reference)
    _counted(line, "EFBIG")


def test_generate_name_too_long(mv_tree, tmp_path):
    out = tmp_path / ("n" * 300) / "labels"
    line = one_error(run(_gen.gen_args(mv_tree, out)), tmp_path, "ENAMETOOLONG")
    _counted(line, "ENAMETOOLONG")


def test_generate_into_a_read_only_folder(mv_tree, tmp_path):
    with tmpfs(tmp_path / "fs", "64k") as fs:
        read_only(fs)
        r = run(_gen.gen_args(mv_tree, fs / "labels"))
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-3000:]
        assert r.stderr.count("error:") == 1 and f"{fs} is not writable" in r.stderr, r.stderr
        _counted("", "EROFS (pre-check, exit 2)", "--out folder")


def test_generate_an_existing_label_set_turned_read_only(mv_tree, mv_reference, tmp_path):
    """A label set on a read-only mount: the rerun is refused in one line, the labels stay readable."""
    with tmpfs(tmp_path / "fs", "16m") as fs:
        out = fs / "labels"
        assert run(_gen.gen_args(mv_tree, out, "--sequences", "0")).returncode == 0
        read_only(fs)
        r = run(_gen.gen_args(mv_tree, out))
        assert r.returncode in (1, 2) and "Traceback" not in r.stderr, r.stderr[-3000:]
        assert r.stderr.count("error:") == 1 and str(fs) in r.stderr, r.stderr
        assert run(["manifest", "verify", out]).returncode == 0
        _counted("", "EROFS (pre-check, exit 2)", "label set on a read-only mount")


def test_generate_into_sys(mv_tree):
    r = run(_gen.gen_args(mv_tree, "/sys/foo"))
    assert r.returncode in (1, 2) and "Traceback" not in r.stderr, r.stderr[-3000:]
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1 and "/sys" in lines[0], r.stderr
    _counted("", "protected path /sys", "--out folder")


def test_main_names_an_escaped_os_error():
    from distill.cli.app import os_error_line

    e = OSError(errno.EACCES, "Permission denied", "/x/y")
    assert os_error_line(e) == "/x/y: Permission denied (EACCES)"


def test_generate_with_an_immutable_lock_file(mv_tree, mv_reference, tmp_path):
    """A lock file the OS will not open for writing (chattr +i): one line naming it; writable again, the run ends."""
    import subprocess

    out = tmp_path / "labels"
    assert run(_gen.gen_args(mv_tree, out, "--sequences", "0")).returncode == 0
    lock = out / ".lock"
    lock.touch()
    if subprocess.run(["chattr", "+i", str(lock)], capture_output=True).returncode != 0:
        pytest.skip("chattr +i is not permitted here")
    try:
        line = one_error(run(_gen.gen_args(mv_tree, out)), lock, "EPERM")
    finally:
        subprocess.run(["chattr", "-i", str(lock)], capture_output=True)
    assert run(["manifest", "verify", out]).returncode == 0
    assert run(_gen.gen_args(mv_tree, out)).returncode == 0
    _finished_like(out, mv_reference, shards=False)  # two runs: sequence 0's shards, then the rest's
    _counted(line, "EPERM (chattr +i)", "lock file")


def test_report_disk_full_then_rerun(mv_reference, tmp_path):
    with tmpfs(tmp_path / "fs", "8k") as fs:
        out = fs / "rep"
        line = one_error(run(["report", mv_reference[0], "--out", out]), out, "ENOSPC")
        assert not (out / "index.html").exists() and not list(out.rglob(".*.tmp-*"))
        resize(fs, "16m")
        r = run(["report", mv_reference[0], "--out", out])
        assert r.returncode == 0 and (out / "index.html").is_file(), r.stderr[-3000:]
        _counted(line, "ENOSPC", "report")


def _fill(fs) -> None:
    """Fill the tmpfs at ``fs`` to the last byte with a ballast file."""
    with open(fs / "ballast", "wb", buffering=0) as f:
        try:
            while True:
                f.write(b"\0" * 4096)
        except OSError as e:
            assert e.errno == errno.ENOSPC


def test_repair_on_a_full_disk_then_rerun(mv_tree, mv_reference, tmp_path):
    with tmpfs(tmp_path / "fs", "16m") as fs:
        out = fs / "labels"
        assert run(_gen.gen_args(mv_tree, out)).returncode == 0
        (out / "manifest" / "CURRENT").unlink()
        _fill(fs)
        line = one_error(run(["manifest", "repair", out, "--root", mv_tree]), out, "ENOSPC")
        (fs / "ballast").unlink()
        r = run(["manifest", "repair", out, "--root", mv_tree])
        assert r.returncode == 0, r.stderr[-3000:]
        _finished_like(out, mv_reference)
        _counted(line, "ENOSPC", "repair")


def test_refused_curve_append_keeps_the_earlier_lines(tmp_path):
    from distill.training.curves import append_curve, read_curve

    with tmpfs(tmp_path / "fs", "8k") as fs:
        curve = fs / "val.jsonl"
        append_curve(curve, {"global_step": 1, "loss": 1.0})
        before = curve.read_bytes()
        _fill(fs)
        with pytest.raises(WriteError) as e:
            append_curve(curve, {"global_step": 2, "loss": 0.5, "pad": "x" * 20_000})
        assert e.value.path == curve and "(ENOSPC)" in e.value.reason
        assert curve.read_bytes() == before and [r["global_step"] for r in read_curve(curve)] == [1]
        _counted(f"error: {e.value}", "ENOSPC")


def test_generate_two_dask_workers_disk_full_then_resume(mv_tree, mv_reference, tmp_path):
    """A refused shard write on a dask worker: the same one line (no worker traceback), then the resume."""
    with tmpfs(tmp_path / "fs", "16k") as fs:
        out = fs / "labels"
        args = [*_gen.gen_args(mv_tree, out), "--workers", "2"]
        line = one_error(run(args), out, "ENOSPC")
        resize(fs, "16m")
        r = run(args)
        assert r.returncode == 0, r.stderr[-3000:]
        _finished_like(out, mv_reference)
        _counted(line, "ENOSPC (2 dask workers)")
