"""A lock file so that two writers on one LABELS folder cannot corrupt it.

``LABELS/.lock`` is held with ``fcntl.flock``: the kernel drops the lock when its holder dies (even by
SIGKILL), so a stale file is simply re-locked, with no check-then-delete race between two newcomers. The
file holds {"pid", "host", "started"} of the holder so that a refused writer can say who holds it. flock is
advisory. A Linux NFS client carries flock out as a POSIX lock on the whole file, held by the server, so it
excludes writers on other hosts too (unless the mount is ``nolock`` or ``local_lock=flock|all``: then only on the
same host). A file system that refuses flock (NFSv3 without a lock daemon: ENOLCK; Lustre mounted without
``-o flock``: ENOSYS) is reported as a DataError naming the lock file. docs/cluster.md: what a cluster shares.
"""

from __future__ import annotations

import errno
import fcntl
import json
import os
import socket
import time
from pathlib import Path

from distill.labels.errors import DataError, write_error


class LockedError(DataError):
    """LABELS is locked by another live process."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


class LabelsLock:
    """Context manager: ``with LabelsLock(labels_dir): ...`` holds LABELS/.lock (any folder's: a reproduce cell's
    too, distill.reproduce.lock)."""

    def __init__(self, labels_dir: str | Path) -> None:
        self.path = Path(labels_dir) / ".lock"
        self.held = False
        self._fd: int | None = None

    def holder(self) -> dict | None:
        """The holder's {"pid", "host", "started"}, or None if there is no readable lock file."""
        try:
            return json.loads(self.path.read_text())
        except (OSError, ValueError):
            return None

    def acquire(self) -> LabelsLock:
        """Take the lock or raise LockedError naming the holder."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        for _ in range(10):
            existed = self.path.exists()
            fd = os.open(self.path, os.O_CREAT | os.O_RDWR, 0o644)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                time.sleep(0.05)  # the holder may be writing its info right now
                info = self.holder() or {}
                raise LockedError(
                    self.path,
                    f"locked by another distill process (pid {info.get('pid', '?')} on "
                    f"{info.get('host', '?')}); wait for it to finish",
                ) from None
            except OSError as e:  # ENOLCK, ENOSYS, EOPNOTSUPP: a file system without (shared) locks
                os.close(fd)
                if not existed:  # leave the folder as it was
                    self.path.unlink(missing_ok=True)
                raise DataError(self.path, f"cannot take the lock: the file system refuses flock "
                                           f"({os.strerror(e.errno or 0)}, {errno.errorcode.get(e.errno or 0, '?')}); "
                                           "mount it with lock support (NFSv3: rpc.statd running; Lustre: "
                                           "-o flock) or put this folder on a local disk") from None
            # The previous holder unlinks the file on release: make sure we locked the file that is there now.
            try:
                same = os.fstat(fd).st_ino == os.stat(self.path).st_ino
            except FileNotFoundError:
                same = False
            if not same:
                os.close(fd)
                continue
            me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
            try:
                os.ftruncate(fd, 0)
                os.pwrite(fd, json.dumps(me).encode(), 0)
            except OSError as e:  # a full disk: name the lock file (an fd's error names no file)
                os.close(fd)
                raise write_error(self.path, e) or e from e
            self._fd, self.held = fd, True
            return self
        raise LockedError(self.path, "could not take the lock (the lock file keeps changing)")

    def release(self) -> None:
        """Remove the lock file, then drop the lock."""
        if self.held and self._fd is not None:
            self.path.unlink(missing_ok=True)
            os.close(self._fd)
            self._fd, self.held = None, False

    def __enter__(self) -> LabelsLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
