"""The error types for bad data files and refused writes: each names the file and the problem."""

from __future__ import annotations

import errno
import os
import re
from pathlib import Path


class DataError(ValueError):
    """A data file is missing, unreadable or malformed.

    Args:
        path: the offending file (or folder).
        problem: what is wrong with it, in words a user can act on.
    """

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class ConfigError(ValueError):
    """A bad option, config value or combination of them: a usage error (exit code 2).

    Lives in the bottom layer so that every package can raise it; ``distill.errors`` re-exports it.
    """


class WrongKindError(DataError, ConfigError):
    """An input path that exists but is not what the command reads (a file for a folder, a folder that is no KITTI
    tree, a KITTI tree given as LABELS): a usage error, exit 2, as ``ConfigError``; still a DataError naming the
    path, for callers that catch those."""


class WriteError(DataError):
    """The OS refused a write: ``path`` (what the command was writing) and ``reason``, e.g.
    ``No space left on device (ENOSPC)``. Raised by :func:`distill.labels.atomic.atomic_path` for every write
    that goes through it; the CLI prints it as one line and exits 1."""

    def __init__(self, path: str | Path, reason: str) -> None:
        super().__init__(path, reason)
        self.reason = reason

    def __reduce__(self):  # pickled whole: dask workers return it to the client
        return type(self), (self.path, self.reason)


_ERRNO_IN_TEXT = re.compile(r"(?:errno\s*=?\s*|os error )(\d+)", re.IGNORECASE)


def os_reason(exc: BaseException) -> str | None:
    """The OS reason behind ``exc`` as ``strerror (ECODE)``, or None when it carries no errno.

    h5py and pyarrow wrap OS errors in their own messages (``errno = 27, error message = 'File too large'``,
    ``[errno 28] No space left on device``); the errno is read from the text when the exception lacks it.
    """
    code = getattr(exc, "errno", None)
    if not isinstance(code, int):
        m = _ERRNO_IN_TEXT.search(str(exc))
        code = int(m.group(1)) if m else None
    if code is None or code not in errno.errorcode:
        return None
    return f"{os.strerror(code)} ({errno.errorcode[code]})"


def write_error(path: str | Path, exc: BaseException) -> WriteError | None:
    """``exc`` as a WriteError naming ``path`` when an OS reason lies behind it, else None."""
    if isinstance(exc, WriteError):
        return exc
    reason = os_reason(exc)
    return None if reason is None else WriteError(path, reason)
