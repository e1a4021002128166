"""Paths read from a file (a manifest row, a config key) stay inside the folder they are relative to.

A manifest stores shard paths relative to LABELS and image paths relative to the KITTI root; a shipped student's
record names its weights file relative to the record's folder. :func:`within` joins such a path to its root,
resolves both (symlinks included, ``os.path.realpath`` semantics: a path that does not exist yet resolves as far
as it exists) and refuses the result unless it lies inside the resolved root. So ``../outside/secret.png``, an
absolute path and a symlink inside the root that points out of it are all refused, while a root that is itself a
symlink (or lies under one) still holds its files.
"""

from __future__ import annotations

from pathlib import Path

from distill.labels.errors import DataError


def within(root: str | Path, rel: str | Path, source: str | Path, where: str, what: str = "its root") -> Path:
    """The resolved path of ``rel`` under ``root``; DataError naming ``source`` when it lies outside.

    Args:
        root: the folder ``rel`` is relative to.
        rel: the path as the file holds it (relative; an absolute path is refused).
        source: the manifest or config file that holds ``rel`` (the message names it).
        where: which row or key holds it, e.g. ``row kitti15/training/000000_10 l1`` or ``key file``.
        what: the root in words, e.g. ``the KITTI root`` (the message names it with its path).
    Returns:
        The absolute, resolved path (``root`` / ``rel`` with every symlink followed).
    """
    base = Path(root).resolve()
    text = str(rel)
    if not text:
        raise DataError(source, f"{where}: the path is empty; it must name a file inside {what} {base}")
    if Path(text).is_absolute():
        raise DataError(source, f"{where}: path {text!r} is absolute, outside {what} {base} (paths there are "
                                "relative to it)")
    p = (base / text).resolve()
    if p != base and base not in p.parents:
        via = " through a symlink" if ".." not in Path(text).parts else ""  # nothing else leads out
        raise DataError(source, f"{where}: path {text!r} resolves outside {what} {base}{via} (to {p})")
    return p
