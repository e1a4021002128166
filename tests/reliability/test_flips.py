"""Every single-byte flip in a shard's data chunks is detected: by `manifest verify` (sha256 + fletcher32 + read
back) and by the reader alone (fletcher32 per chunk), measured over many random flips."""

from __future__ import annotations

import random
import shutil

import h5py

from distill.generate.inspect import verify
from distill.labels.errors import DataError
from distill.labels.manifest import Manifest, inside
from distill.labels.shard import open_shard, read_labels
from tests.conftest import FULL
from tests.reliability.figures import record

N_FLIPS = 2000 if FULL else 200


def chunk_regions(path) -> list[tuple[str, int, int]]:
    """(dataset, byte offset, size) of every stored chunk of a shard: its data region."""
    out = []
    with h5py.File(path, "r") as f:
        def visit(name, obj):
            if isinstance(obj, h5py.Dataset) and obj.chunks is not None:
                for i in range(obj.id.get_num_chunks()):
                    info = obj.id.get_chunk_info(i)
                    out.append((name, info.byte_offset, info.size))
        f.visititems(visit)
    return out


def _reader_detects(out, rel: str, rows: list[dict]) -> bool:
    try:
        with open_shard(inside(out, rel)) as f:
            for r in rows:
                read_labels(f, int(r["shard_index"]), r["sample_id"])
    except (DataError, OSError):
        return True
    return False


def test_every_single_byte_flip_in_shard_data_is_detected(mv_reference, tmp_path):
    out = tmp_path / "labels"
    shutil.copytree(mv_reference[0], out)
    samples, shards = Manifest(out).read()
    by_shard: dict[str, list[dict]] = {}
    for r in samples.to_pylist():
        by_shard.setdefault(r["shard"], []).append(r)
    regions = [(rel, *reg) for rel in sorted(by_shard) for reg in chunk_regions(inside(out, rel))]
    assert len(regions) >= 10 * 4  # 10 samples, each array one chunk (d1, d2, flow, masks, conf)
    rng = random.Random(20240601)
    missed, missed_read = [], []
    for _ in range(N_FLIPS):
        rel, ds, off, size = rng.choice(regions)
        pos = off + rng.randrange(size)
        path = inside(out, rel)
        data = bytearray(path.read_bytes())
        orig = data[pos]
        data[pos] = orig ^ rng.randrange(1, 256)
        path.write_bytes(bytes(data))
        if verify(out)["ok"]:
            missed.append((rel, ds, pos))
        if not _reader_detects(out, rel, by_shard[rel]):
            missed_read.append((rel, ds, pos))
        data[pos] = orig
        path.write_bytes(bytes(data))
    assert verify(out)["ok"]  # restored: clean again (the check itself is not always failing)
    record("flips_tried", N_FLIPS)
    record("flips_detected", N_FLIPS - len(missed))
    record("flips_detected_read", N_FLIPS - len(missed_read))
    assert not missed, missed[:5]
    assert not missed_read, missed_read[:5]
