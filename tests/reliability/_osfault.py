"""Real OS refusals for the drills of test_os_faults.py: a small tmpfs that fills up, a read-only folder, a
file-size limit (RLIMIT_FSIZE) on a subprocess, and the check of the one ``error:`` line that must follow."""

from __future__ import annotations

import contextlib
import resource
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.reliability import _gen


def _mount(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["mount", *args], capture_output=True, text=True)


@contextlib.contextmanager
def tmpfs(path: Path, size: str) -> Iterator[Path]:
    """A tmpfs of ``size`` (e.g. ``64k``) at ``path``, unmounted at the end; skips where mounting is refused."""
    path.mkdir(parents=True, exist_ok=True)
    r = _mount("-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path))
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield path
    finally:
        subprocess.run(["umount", "-l", str(path)], capture_output=True)


def resize(path: Path, size: str) -> None:
    """Give the tmpfs at ``path`` more room (its files stay)."""
    r = _mount("-o", f"remount,size={size}", str(path))
    assert r.returncode == 0, r.stderr


def read_only(path: Path) -> None:
    """Remount the tmpfs at ``path`` read-only (root ignores mode bits, not a read-only mount)."""
    r = _mount("-o", "remount,ro", str(path))
    assert r.returncode == 0, r.stderr


def run(args: list[str], fsize: int | None = None, timeout: float = 300) -> subprocess.CompletedProcess:
    """``distill ARGS`` as a subprocess; ``fsize``: RLIMIT_FSIZE in bytes (no file may grow past it)."""

    def limit() -> None:
        if fsize is not None:
            resource.setrlimit(resource.RLIMIT_FSIZE, (fsize, fsize))

    return subprocess.run([sys.executable, "-m", "distill", *map(str, args)], cwd=_gen.REPO, env=_gen.env(),
                          capture_output=True, text=True, timeout=timeout, preexec_fn=limit)


def one_error(r: subprocess.CompletedProcess, under: Path | str, code: str, exit_codes=(1,)) -> str:
    """Assert the run ended with one ``error:`` line naming a path under ``under`` and ``(CODE)``; returns it."""
    assert r.returncode in exit_codes, (r.returncode, r.stderr[-3000:])
    assert "Traceback" not in r.stderr and "Exception ignored" not in r.stderr, r.stderr[-3000:]
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]
    assert len(lines) == 1, r.stderr[-3000:]
    assert str(under) in lines[0] and f"({code})" in lines[0], lines[0]
    return lines[0]


def point(line: str) -> str:
    """The kind of file an error line names (the write point it came from)."""
    for part, name in (("shards/", "shard"), ("fragments/", "manifest fragment"), ("/manifest/", "manifest"),
                       ("state.pt", "train checkpoint"), ("stage", "train stage export"), ("val.jsonl", "curve"),
                       (".png", "png"), (".txt", "text file")):
        if part in line:
            return name
    return "folder"
