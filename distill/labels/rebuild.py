"""Rebuild a shard table of LABELS/manifest that does not read, from the shard files its sample rows name.

A shard table row holds what the file itself gives: its sha256, its size, the number of rows naming it and
their codec. Each unreadable shard table (``shards-<gen>.parquet`` of the current generation, or a
``*.shards.parquet`` fragment) is replaced, atomically, by the rows of the shards that no readable shard table
holds and whose file is there. A shard that is damaged as well is then found by its chunk checksums and
read-back (``manifest verify``). Sample tables cannot be rebuilt: a shard holds labels, not their provenance.
"""

from __future__ import annotations

import time
from pathlib import Path

import pyarrow as pa

from distill.labels.errors import DataError
from distill.labels.manifest import SAMPLE_SCHEMA, SHARD_SCHEMA, Manifest, _latest, _read_table, _write_table, inside
from distill.labels.shard import sha256_file


def rebuild_shard_tables(labels: str | Path) -> list[str]:
    """Replace every unreadable shard table (the caller holds the lock); the paths replaced."""
    m = Manifest(labels)
    gen = m._current()
    tables = [m.dir / f"shards-{gen}.parquet"] if gen is not None else []
    tables += sorted(m.frag_dir.glob("*.shards.parquet"))
    good, bad = [], []
    for p in tables:
        try:
            good.append(_read_table(p, SHARD_SCHEMA))
        except DataError:
            bad.append(p)
    if not bad:
        return []
    sample_tables = [m.dir / f"samples-{gen}.parquet"] if gen is not None else []
    sample_tables += sorted(m.frag_dir.glob("*.samples.parquet"), key=lambda p: p.stat().st_mtime_ns)
    samples = _latest([_read_table(p, SAMPLE_SCHEMA) for p in sample_tables], "sample_id", SAMPLE_SCHEMA)
    known = {s for t in good for s in t.column("shard").to_pylist()}
    by_shard: dict[str, list[dict]] = {}
    for r in samples.select(["shard", "codec"]).to_pylist():
        if r["shard"] and r["shard"] not in known:
            by_shard.setdefault(r["shard"], []).append(r)
    now = time.time()
    rows = []
    for rel, srows in sorted(by_shard.items()):
        path = inside(labels, rel)
        if path.is_file():
            rows.append({"shard": rel, "sha256": sha256_file(path), "bytes": path.stat().st_size,
                         "samples": len(srows), "codec": srows[0]["codec"], "committed_at": now})
    rebuilt = pa.Table.from_pylist(rows, schema=SHARD_SCHEMA)
    empty = rebuilt.slice(0, 0)
    for i, p in enumerate(bad):
        _write_table(rebuilt if i == 0 else empty, p)
    return [str(p) for p in bad]
