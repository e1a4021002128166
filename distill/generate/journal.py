"""The commit of a repair: its journal (distill.labels.journal) is removed once what it names is labelled again."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa

from distill.generate.inspect import shard_problems
from distill.labels.faults import fault_point
from distill.labels.journal import REPAIRED, clear_journal, read_journal
from distill.labels.manifest import Manifest


def repaired_ids(samples: pa.Table) -> list[str]:
    """Ids of the rows a repair marked failed (their damaged shard removed), waiting to be labelled again."""
    return [r["sample_id"] for r in samples.select(["sample_id", "status", "error"]).to_pylist()
            if r["status"] == "failed" and (r["error"] or "").startswith(REPAIRED)]


def commit_repair(labels: str | Path, manifest: Manifest) -> bool:
    """Remove the journal when every sample it names is ok in an intact shard and no row waits for a repair;
    whether no repair is unfinished now. The caller holds the lock."""
    journal = read_journal(labels)
    if journal is None:
        return True
    samples, shards = manifest.read()
    if repaired_ids(samples):
        return False
    rows = {r["sample_id"]: r for r in samples.to_pylist()}
    named = [rows.get(sid) for sid in journal["samples"]]
    named = [r for r in named if r is not None]  # a sample no longer in the set (e.g. --overwrite dropped it)
    if any(r["status"] != "ok" or not r["shard"] for r in named):
        return False
    meta = {r["shard"]: r for r in shards.to_pylist()}
    by_shard: dict[str, list[dict]] = {}
    for r in named:
        by_shard.setdefault(r["shard"], []).append(r)  # type: ignore[index]
    if any(shard_problems(Path(labels), rel, meta.get(rel), srows) for rel, srows in by_shard.items()):
        return False
    fault_point("repair-commit")
    clear_journal(labels)
    return True
