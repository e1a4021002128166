"""Atomic file writes, the one way this project replaces a file: a temporary sibling, then ``os.replace``.

The temporary file is fsynced before the rename and the folder after it, so after a crash (or a power cut)
the target is either the old file or the complete new one, never a partial file. A crash leaves at most a
hidden ``.<name>.tmp-<hex>`` beside the target; an exception removes it. The temporary name ends in
``.tmp-<hex>``, not the target's suffix, so nothing that lists ``*.h5`` or ``*.parquet`` takes it for data
(``keep_suffix`` is for writers that pick a format by extension, as cv2.imwrite does).

A write the OS refuses (disk full, file-size limit, name too long, read-only folder), whether raised as an
OSError or inside h5py's or pyarrow's own exceptions, leaves as a :class:`~distill.labels.errors.WriteError`
naming the target and the reason; the old file stays as it was.
"""

from __future__ import annotations

import errno
import os
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from distill.labels.errors import write_error


def temporary_name(path: Path, keep_suffix: bool = False) -> Path:
    """The hidden temporary sibling of ``path``: ``.<name>.tmp-<hex>`` (``.<stem>.tmp-<hex><suffix>``)."""
    tag = uuid.uuid4().hex[:12]  # unique across threads and processes writing the same target
    if keep_suffix:
        return path.with_name(f".{path.stem}.tmp-{tag}{path.suffix}")
    return path.with_name(f".{path.name}.tmp-{tag}")


def fsync_path(path: Path) -> None:
    """fsync a file or a folder by path (a folder's fsync makes a rename in it durable)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_folder(folder: Path) -> None:
    try:
        fsync_path(folder)
    except OSError as e:
        if e.errno not in (errno.EINVAL, errno.ENOTSUP):  # file systems that cannot fsync a folder
            raise


@contextmanager
def atomic_path(path: str | Path, fsync: bool = True, keep_suffix: bool = False) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` to write; when the block ends without an exception, it replaces
    ``path``. ``fsync=False`` skips both fsyncs, for files whose completion another file records (a synthetic
    tree's SYNTH.json) or that are hard links of fsynced files."""
    path = Path(path)
    tmp = temporary_name(path, keep_suffix)
    try:
        yield tmp
        if fsync:
            fsync_path(tmp)
        os.replace(tmp, path)
        if fsync:
            _fsync_folder(path.parent)
    except Exception as e:
        about = getattr(e, "filename", None)
        if isinstance(e, OSError) and about is not None and str(about) not in (str(tmp), str(path)):
            raise  # another file (a source the block reads): its own error names it
        refused = write_error(path, e)
        if refused is None or refused is e:
            raise
        raise refused from e
    finally:
        _remove(tmp)


def _remove(tmp: Path) -> None:
    try:
        tmp.unlink(missing_ok=True)
    except OSError:  # the name is too long or the folder is gone: nothing was created there
        pass


def write_bytes_atomic(path: str | Path, data: bytes | memoryview) -> None:
    """Write ``data`` to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
