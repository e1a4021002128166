"""A lock file so that two writers on one LABELS folder cannot corrupt it.

``LABELS/.lock`` is created with O_EXCL and holds {"pid", "host", "started"}. A lock whose holder is a
dead process on this host is stale and taken over; a live holder makes the second writer fail with a
message naming its pid.
"""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

from manifests.errors import DataError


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
    """Context manager: ``with LabelsLock(labels_dir): ...`` holds LABELS/.lock."""

    def __init__(self, labels_dir: str | Path) -> None:
        self.path = Path(labels_dir) / ".lock"
        self.held = False

    def holder(self) -> dict | None:
        try:
            return json.loads(self.path.read_text())
        except (OSError, ValueError):
            return None

    def acquire(self) -> LabelsLock:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        me = {"pid": os.getpid(), "host": socket.gethostname(), "started": time.time()}
        for _ in range(2):
            try:
                fd = os.open(self.path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
            except FileExistsError:
                info = self.holder()
                if info is None:  # being written right now, or garbage: look once more
                    time.sleep(0.2)
                    info = self.holder() or {"pid": -1, "host": socket.gethostname()}
                same_host = info.get("host") == socket.gethostname()
                if same_host and not _alive(int(info.get("pid", -1))):
                    self.path.unlink(missing_ok=True)  # stale: its holder died
                    continue
                raise LockedError(self.path, f"locked by another distill process (pid {info.get('pid')} on "
                                             f"{info.get('host')}); wait for it, or delete the file if that "
                                             "process is gone") from None
            with os.fdopen(fd, "w") as f:
                json.dump(me, f)
            self.held = True
            return self
        raise LockedError(self.path, "could not take the lock")

    def release(self) -> None:
        if self.held:
            info = self.holder()
            if info is not None and info.get("pid") == os.getpid():
                self.path.unlink(missing_ok=True)
            self.held = False

    def __enter__(self) -> LabelsLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()
