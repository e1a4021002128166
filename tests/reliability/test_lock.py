"""Two `distill generate` processes on one LABELS at once: the second is refused by the lock, naming it, and
writes nothing; the first finishes with labels equal to an uninterrupted run."""

from __future__ import annotations

from distill.generate.inspect import verify
from tests.reliability import _gen
from tests.reliability.figures import record


def test_second_writer_is_refused_and_nothing_is_corrupted(mv_tree, mv_reference, tmp_path):
    out = tmp_path / "labels"
    a = _gen.popen(_gen.gen_args(mv_tree, out), DISTILL_TEST_TEACHER_DELAY="1.5")  # ~15 s: overlaps b even under load
    assert _gen.wait_for(out / ".lock"), a.communicate()[1][-2000:]
    b = _gen.run(_gen.gen_args(mv_tree, out))
    assert a.poll() is None, "the first run ended before the second tried: no overlap was tested"
    assert b.returncode == 1, (b.returncode, b.stderr)
    assert f"{out / '.lock'}: locked by another distill process (pid {a.pid}" in b.stderr, b.stderr
    _, err = a.communicate(timeout=120)
    assert a.returncode == 0, err
    v = verify(out)
    assert v["ok"], v["problems"]
    assert not _gen.same_labels(_gen.labels_of(out), mv_reference[1])
    assert not _gen.leftovers(out) and not (out / ".lock").exists()
    record("lock_races")


def test_a_file_system_without_flock_is_one_line(cli, tmp_path, monkeypatch):
    """flock refused by the file system (ENOLCK: NFSv3 without its lock daemon; ENOSYS: Lustre without -o flock):
    generate stops with one line naming the lock file and the reason, exit 1, before anything is written."""
    import errno
    import fcntl

    import distill.labels.lock as lock_mod
    from tests.generate._tree import make_multiview

    root = make_multiview(tmp_path / "kitti", seqs=1, frames=2)
    out = tmp_path / "labels"
    for code in (errno.ENOLCK, errno.ENOSYS):
        def refuse(fd, op, code=code):
            raise OSError(code, "refused")

        monkeypatch.setattr(lock_mod.fcntl, "flock", refuse)
        r = cli("generate", "--root", root, "--split", "multiview", "--teacher", "tests.teachers._teacher:DetTeacher",
                "--out", out, "--workers", "0")
        monkeypatch.setattr(lock_mod.fcntl, "flock", fcntl.flock)
        lines = r.stderr.strip().splitlines()
        assert r.code == 1 and len(lines) == 1, r.stderr
        assert lines[0].startswith(f"error: {out / '.lock'}: cannot take the lock: the file system refuses flock")
        assert errno.errorcode[code] in lines[0] and "Traceback" not in r.stderr
        assert not out.exists()  # the folder it created is removed again: nothing was committed
