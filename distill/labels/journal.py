"""The repair journal ``LABELS/REPAIR``: a repair's intent, written before it changes a row or a shard.

It names the shards the repair rebuilds, their samples and the ``--root`` it was given (JSON ``{"shards",
"samples", "root", "started_at"}``),
is written atomically (distill.labels.atomic) and is removed last, once every sample it names is labelled
again in an intact shard. While it exists the label set reads as damaged (``manifest verify`` exits 1
naming the command that finishes the repair); ``manifest repair`` and ``generate`` finish it.
A journal that does not parse still counts as an unfinished repair.
"""

from __future__ import annotations

import json
import time
from collections.abc import Iterable
from pathlib import Path

from distill.labels.atomic import write_text_atomic

NAME = "REPAIR"
# the error of a row whose shard a repair removed; the sample is labelled again by repair or generate
REPAIRED = "damaged shard, relabelled by distill manifest repair"


def journal_path(labels: str | Path) -> Path:
    return Path(labels) / NAME


def write_journal(labels: str | Path, shards: Iterable[str], samples: Iterable[str], root: str | None = None) -> None:
    """Record (atomically) that a repair rebuilds ``shards`` and relabels ``samples`` (from ``root``: --root)."""
    info = {"shards": sorted(set(shards)), "samples": sorted(set(samples)), "root": root, "started_at": time.time()}
    write_text_atomic(journal_path(labels), json.dumps(info, indent=1))


def read_journal(labels: str | Path) -> dict | None:
    """The unfinished repair's journal (None: no repair is unfinished); an unreadable one reads as naming nothing."""
    p = journal_path(labels)
    if not p.exists():
        return None
    try:
        info = json.loads(p.read_text(encoding="utf-8"))
        root = info.get("root")
        return {"shards": [str(x) for x in info["shards"]], "samples": [str(x) for x in info["samples"]],
                "root": str(root) if root else None}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        return {"shards": [], "samples": [], "root": None}


def clear_journal(labels: str | Path) -> None:
    """Remove the journal: the repair it names is committed (and any temporary journal a crash left)."""
    journal_path(labels).unlink(missing_ok=True)
    for p in Path(labels).glob(f".{NAME}.tmp-*"):
        p.unlink(missing_ok=True)


def resume_command(labels: str | Path, root: str | None = None) -> str:
    """The command that finishes a repair (``root``: the --root to give, for a tree that moved)."""
    return f"distill manifest repair {labels}" + (f" --root {root}" if root else "")


def unfinished(labels: str | Path, info: dict, root: str | None = None) -> str:
    """verify's line for an unfinished repair."""
    n = len(info["samples"])
    return (f"a repair is unfinished ({n} samples of {len(info['shards'])} shards to relabel, "
            f"{journal_path(labels)}): run `{resume_command(labels, root)}` to finish it")
