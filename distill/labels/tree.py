"""Where a manifest row's images are, and whether a KITTI tree is the one the row was labelled from.

A row (manifest schema 3) stores its four image paths relative to the KITTI root (``l1`` … ``r2``), the
absolute root it was labelled from (``kitti_root``) and the byte sizes of the four files (``inputs``, JSON
``{image: [bytes, mtime_ns]}``). The sizes are the tree's identity: PNGs are compressed, so another tree's
image of the same name has another size, while a moved or copied tree keeps every size (a copy changes the
mtimes, which are therefore not compared). The check costs one ``stat`` per image, and it also refuses
labels whose images were changed in place after labelling.

Rows of schema 4 also hold the sha256 of the four files (``input_sha256``, JSON ``{image: sha256}``): ``manifest
verify --hash`` compares content, for trees whose files have the sizes of the labelled ones. Rows of schema 2
hold absolute paths; :func:`image_path` maps them onto a new root when they lie under the recorded one.

Every image path is resolved and refused unless it lies inside its root (distill.labels.within): a row cannot
make a reader open a file outside the KITTI tree, by ``../``, an absolute path or a symlink.
"""

from __future__ import annotations

import json
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

from distill.labels.errors import ConfigError, DataError
from distill.labels.shard import IMAGE_KEYS, sha256_file
from distill.labels.within import within


def relative(path: str | Path, root: str | Path) -> str:
    """``path`` relative to ``root`` (POSIX form), as a row stores it; unchanged when it lies outside."""
    try:
        return Path(path).relative_to(root).as_posix()
    except ValueError:
        return str(path)


def _source(labels: str | Path | None) -> Path:
    """The manifest a row was read from, for messages."""
    return Path(labels) / "manifest" if labels is not None else Path("manifest")


def _rel_of(row: Mapping, key: str, labels: str | Path | None) -> str:
    """The row's path of image ``key`` relative to its recorded kitti_root: as stored (schema 3), or cut from an
    absolute schema-2 path under kitti_root. DataError for an absolute path outside it."""
    text = str(row[key] or "")
    if not Path(text).is_absolute():
        return text
    recorded = Path(row.get("kitti_root") or "/")
    try:
        return Path(text).relative_to(recorded).as_posix()
    except ValueError:
        raise DataError(_source(labels), f"row {row.get('sample_id')} {key}: path {text!r} is absolute and "
                                         f"outside the KITTI root {recorded} the row records") from None


def image_path(row: Mapping, key: str, root: str | Path | None = None, labels: str | Path | None = None) -> Path:
    """Where image ``key`` (l1, r1, l2, r2) of a manifest row is: under ``root`` (default: the row's kitti_root),
    resolved (symlinks followed).

    A relative path (schema 3) is joined to the root; an absolute one (schema 2) lying under the recorded
    kitti_root is moved under ``root``. DataError naming ``labels``' manifest, the row, the key and the path when
    the path resolves outside the root (``../``, an absolute path elsewhere, a symlink that leads out;
    distill.labels.within).
    """
    base = Path(root) if root is not None else Path(row.get("kitti_root") or ".")
    return within(base, _rel_of(row, key, labels), _source(labels), f"row {row.get('sample_id')} {key}",
                  "the KITTI root")


def check_row_paths(rows: Iterable[Mapping], labels: str | Path | None = None) -> None:
    """DataError for the first row whose image paths leave its kitti_root on their face (``..`` past the root,
    an absolute path elsewhere), without touching the filesystem: what every reader of a manifest refuses
    (distill.labels.manifest). Symlinks are followed where the images are opened (:func:`image_path`)."""
    for row in rows:
        for key in IMAGE_KEYS:
            if not row.get(key):
                continue
            rel = _rel_of(row, key, labels)
            norm = os.path.normpath(rel)
            if rel.startswith("/") or norm == ".." or norm.startswith("../"):
                raise DataError(_source(labels), f"row {row.get('sample_id')} {key}: path {rel!r} resolves outside "
                                                 f"the KITTI root {row.get('kitti_root')}")


def _recorded_sizes(row: Mapping) -> dict[str, int]:
    try:
        inputs = json.loads(row.get("inputs") or "{}")
        return {k: int(inputs[k][0]) for k in IMAGE_KEYS if k in inputs}
    except (ValueError, TypeError, KeyError, IndexError):
        return {}


def recorded_hashes(row: Mapping) -> dict[str, str]:
    """The sha256 of each input image at labelling time (``input_sha256``, manifest schema 4; {} before)."""
    try:
        found = json.loads(row.get("input_sha256") or "{}")
        return {k: str(found[k]) for k in IMAGE_KEYS if k in found}
    except (ValueError, TypeError):
        return {}


def tree_problem(rows: Iterable[Mapping], root: str | Path | None, labels: str | Path | None = None,
                 hashes: bool = False) -> tuple[str, str] | None:
    """(recorded root, what differs) when the images of ``rows`` under ``root`` (None: each row's recorded root)
    are not the files they were labelled from: missing, or of another size, or with ``hashes`` of other content
    (sha256, where the row records it). None when every one matches. DataError for a path that leads outside
    its root (:func:`image_path`)."""
    sizes: dict[Path, int] = {}
    digests: dict[Path, str] = {}
    bad, total, first, recorded = 0, 0, "", ""
    for row in rows:
        want_sha = recorded_hashes(row) if hashes else {}
        for key, want in _recorded_sizes(row).items():
            path = image_path(row, key, root, labels)
            if path not in sizes:
                try:
                    sizes[path] = path.stat().st_size
                except OSError:
                    sizes[path] = -1
            total += 1
            have = None
            if sizes[path] != want:
                have = "is missing" if sizes[path] < 0 else f"has {sizes[path]} bytes, labelled from {want}"
            elif key in want_sha:
                if path not in digests:
                    try:
                        digests[path] = sha256_file(path)
                    except OSError as e:
                        digests[path] = f"unreadable ({e.strerror})"
                if digests[path] != want_sha[key]:
                    have = f"has sha256 {digests[path][:12]}…, labelled from {want_sha[key][:12]}…"
            if have is not None:
                bad += 1
                if not first:
                    recorded = str(row.get("kitti_root") or "")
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
    found = tree_problem(rows, root, labels)
    if found is None:
        return
    recorded, what = found
    if root is not None:
        raise ConfigError(f"--root {root}: not the KITTI tree {labels} was labelled from ({recorded}): {what}")
    raise DataError(Path(recorded), f"no longer holds the images {labels} was labelled from ({what}); if the "
                                    "tree moved, give its new root (--root)")
