"""distill.labels.atomic: a failed or killed write leaves the old file; a good one replaces it whole, fsynced."""

import os
import stat
import subprocess
import sys
from pathlib import Path

import pytest

import distill.labels.atomic as atomic
from distill.labels.atomic import atomic_path, write_text_atomic

ROOT = Path(__file__).resolve().parents[2]


def test_failed_write_keeps_the_old_file_and_no_temporary(tmp_path):
    target = tmp_path / "stats.txt"
    write_text_atomic(target, "old\n")
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_text("half")
        raise RuntimeError("crash mid-write")
    assert target.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["stats.txt"]


def test_write_killed_before_the_replace_keeps_the_old_file(tmp_path):
    target = tmp_path / "samples-1.parquet"
    write_text_atomic(target, "old")
    code = ("import os, sys; from distill.labels.atomic import atomic_path\n"
            "with atomic_path(sys.argv[1]) as tmp:\n"
            "    tmp.write_text('half of the new')\n"
            "    os._exit(9)\n")  # as SIGKILL: no finally, no cleanup
    r = subprocess.run([sys.executable, "-c", code, str(target)], cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 9
    assert target.read_text() == "old"
    (left,) = [p for p in tmp_path.iterdir() if p != target]
    # the partial file is hidden and ends in .tmp-<hex>: no listing of *.parquet (or the target's name) takes it
    assert left.name.startswith(".samples-1.parquet.tmp-") and left.suffix.startswith(".tmp-")
    assert list(tmp_path.glob("*.parquet")) == [target]


def test_file_and_folder_are_fsynced(tmp_path, monkeypatch):
    synced = []
    real_fsync, real_replace = os.fsync, os.replace

    def fsync(fd):
        synced.append("folder" if stat.S_ISDIR(os.fstat(fd).st_mode) else "file")
        real_fsync(fd)

    def replace(src, dst):
        synced.append("replace")
        real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "fsync", fsync)
    monkeypatch.setattr(atomic.os, "replace", replace)
    write_text_atomic(tmp_path / "a.json", "{}")
    assert synced == ["file", "replace", "folder"]  # the data is on disk before the name, the name after
    synced.clear()
    with atomic_path(tmp_path / "b.png", fsync=False) as tmp:
        tmp.write_bytes(b"x")
    assert synced == ["replace"]


def test_temporary_keeps_the_suffix_when_asked_and_replaces_the_target(tmp_path):
    target = tmp_path / "chart.png"
    with atomic_path(target, keep_suffix=True) as tmp:
        assert tmp.suffix == ".png" and tmp.parent == tmp_path and tmp.name.startswith(".")
        tmp.write_bytes(b"new")
    assert target.read_bytes() == b"new" and sorted(p.name for p in tmp_path.iterdir()) == ["chart.png"]
