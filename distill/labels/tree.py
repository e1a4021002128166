"""Where a manifest row's images are, and whether a KITTI tree is the one the row was labelled from.

A row (manifest schema 3) stores its four image paths relative to the KITTI root (``l1`` … ``r2``), the
absolute root it was labelled from (``kitti_root``) and the byte sizes of the four files (``inputs``, JSON
``{image: [bytes, mtime_ns]}``). The sizes are the tree's identity: PNGs are compressed, so another tree's
image of the same name has another size, while a moved or copied tree keeps every size (a copy changes the
mtimes, which are therefore not compared). The check costs one ``stat`` per image, and it also refuses
labels whose images were changed in place after labelling.

Rows of schema 2 hold absolute paths; :func:`image_path` maps them onto a new root when they lie under the
recorded one.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Mapping
from pathlib import Path

from distill.labels.errors import ConfigError, DataError
from distill.labels.shard import IMAGE_KEYS


def relative(path: str | Path, root: str | Path) -> str:
    """``path`` relative to ``root`` (POSIX form), as a row stores it; unchanged when it lies outside."""
    try:
        return Path(path).relative_to(root).as_posix()
    except ValueError:
        return str(path)


def image_path(row: Mapping, key: str, root: str | Path | None = None) -> Path:
    """Where image ``key`` (l1, r1, l2, r2) of a manifest row is: under ``root`` (default: the row's kitti_root).

    A relative path (schema 3) is joined to the root. An absolute one (schema 2) is moved under ``root`` when it
    lies under the recorded kitti_root, else used as it is.
    """
    p = Path(row[key])
    recorded = Path(row.get("kitti_root") or ".")
    if not p.is_absolute():
        return (Path(root) if root is not None else recorded) / p
    if root is None:
        return p
    try:
        return Path(root) / p.relative_to(recorded)
    except ValueError:
        return p


def _recorded_sizes(row: Mapping) -> dict[str, int]:
    try:
        inputs = json.loads(row.get("inputs") or "{}")
        return {k: int(inputs[k][0]) for k in IMAGE_KEYS if k in inputs}
    except (ValueError, TypeError, KeyError, IndexError):
        return {}


def tree_problem(rows: Iterable[Mapping], root: str | Path | None) -> tuple[str, str] | None:
    """(recorded root, what differs) when the images of ``rows`` under ``root`` (None: each row's recorded root)
    are not the files they were labelled from: missing, or of another size. None when every one matches."""
    sizes: dict[Path, int] = {}
    bad, total, first, recorded = 0, 0, "", ""
    for row in rows:
        for key, want in _recorded_sizes(row).items():
            path = image_path(row, key, root)
            if path not in sizes:
                try:
                    sizes[path] = path.stat().st_size
                except OSError:
                    sizes[path] = -1
            total += 1
            if sizes[path] != want:
                bad += 1
                if not first:
                    recorded = str(row.get("kitti_root") or "")
                    have = "is missing" if sizes[path] < 0 else f"has {sizes[path]} bytes, labelled from {want}"
                    first = f"{path} {have}"
    if not bad:
        return None
    return recorded, f"{bad} of {total} images differ, e.g. {first}"


def check_tree(rows: Iterable[Mapping], root: str | Path | None, labels: str | Path) -> None:
    """Refuse to read the images of ``rows`` (manifest rows of ``labels``) from ``root`` unless they are the files
    the rows were labelled from.

    ConfigError when ``root`` is given and is another tree (or lacks the images); DataError when no root is given
    and the recorded one no longer holds them (the tree moved: its new root must be given).
    """
    found = tree_problem(rows, root)
    if found is None:
        return
    recorded, what = found
    if root is not None:
        raise ConfigError(f"--root {root}: not the KITTI tree {labels} was labelled from ({recorded}): {what}")
    raise DataError(Path(recorded), f"no longer holds the images {labels} was labelled from ({what}); if the "
                                    "tree moved, give its new root (--root)")
