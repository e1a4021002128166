"""The one line ``train`` prints about the samples of its selection that it skips: how many, and why."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from pathlib import Path

from distill.labels.journal import REPAIRED, read_journal, resume_command
from distill.labels.store import LabelStore


def skipped_line(store: LabelStore, split: str, sequences: Sequence[int], what: str) -> str | None:
    """"``what``: skipping N of M samples of the selection (K: reason; ...)", None when none is skipped.

    Rows that are not ok carry no labels: failed ones (their error, retried by generate) and those whose shard a
    repair removed (``distill manifest repair`` labels them again). An unfinished repair is named too.
    """
    rows = store.table(split=split, sequences=sequences, status=None).select(["status", "error"]).to_pylist()
    why: Counter[str] = Counter()
    for r in rows:
        if r["status"] == "ok":
            continue
        error = r["error"] or ""
        if error.startswith(REPAIRED):
            why[f"unlabelled, their damaged shard removed: run `{resume_command(store.root)}`"] += 1
        else:
            why[f"failed ({error.split(':')[0] or 'no error recorded'}; distill generate retries them)"] += 1
    unfinished = read_journal(Path(store.root)) is not None
    if not why and not unfinished:
        return None
    reasons = "; ".join(f"{n} {w}" for w, n in why.most_common())
    if unfinished:
        reasons = "; ".join(filter(None, [reasons, f"a repair of {store.root} is unfinished: run "
                                                   f"`{resume_command(store.root)}`"]))
    n = sum(why.values())
    return f"{what}: skipping {n} of {len(rows)} samples of the selection ({reasons})"
