"""The Parquet manifest of a LABELS folder: one row per sample, one row per shard.

Layout under LABELS::

    shards/<split>/<name>.h5                     immutable shard files (distill.labels.shard)
    manifest/CURRENT                             {"schema_version", "generation"}: the commit point of compaction
    manifest/samples-<gen>.parquet, shards-<gen>.parquet          the compacted tables
    manifest/fragments/<name>.<uuid>.shards.parquet, .samples.parquet   commits since the last compaction

A task's rows are committed after its shard is in place: first its shard-table fragment, then its
sample fragment (the commit point: a shard fragment no sample row refers to is ignored). Every file is
written through ``distill.labels.atomic`` (a temporary name, fsynced, ``os.replace``d, folder fsynced). Reading
unions the compacted tables and the fragments and keeps, per sample id, the row committed last. Shard
paths are relative to LABELS; a path that resolves outside LABELS is rejected. Image paths are relative to
the row's KITTI root (distill.labels.tree), and a row whose image path leads out of it (``..``, an absolute path
elsewhere) is rejected too; tables of schema version 2 (absolute image paths) and 3 (no ``input_sha256``) still
read.
"""

from __future__ import annotations

import json
import time
import uuid
from collections.abc import Iterable, Mapping
from pathlib import Path

import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from distill.labels.atomic import atomic_path, write_text_atomic
from distill.labels.errors import DataError
from distill.labels.faults import fault_point
from distill.labels.shard import IMAGE_KEYS
from distill.labels.tree import check_row_paths
from distill.labels.within import within

SCHEMA_VERSION = 4  # 2: shard_version 2 (predictor residuals, folded/packed masks); 3: image paths relative
# to kitti_root (distill.labels.tree); 4: input_sha256, the content hashes of the input images
READABLE_VERSIONS = (2, 3, 4)  # schema 2's absolute image paths still resolve (distill.labels.tree.image_path)
ADDED_COLUMNS = {"input_sha256": 4}  # column -> the schema version that added it: older tables read it as null
_META_KEY = b"distill_schema_version"
# What every row must hold (first column of the table -> names): the keys that merging and locating rows rely on.
_REQUIRED = {"sample_id": ("sample_id", "status", "committed_at"),
             "shard": ("shard", "sha256", "bytes", "committed_at")}
READ_ATTEMPTS = 5  # reads of a manifest that a compaction keeps changing under it (one compaction per run)

SAMPLE_SCHEMA = pa.schema([
    ("sample_id", pa.string()), ("split", pa.string()), ("seq", pa.int32()), ("t", pa.int32()),
    ("source", pa.string()), ("kitti_root", pa.string()),  # the absolute root the sample was labelled from
    ("l1", pa.string()), ("r1", pa.string()), ("l2", pa.string()), ("r2", pa.string()),  # relative to kitti_root
    ("inputs", pa.string()),  # JSON {image: [bytes, mtime_ns]}: the input file identities (distill.labels.tree)
    ("input_sha256", pa.string()),  # JSON {image: sha256} of the input files (schema 4; verify --hash)
    ("height", pa.int32()), ("width", pa.int32()),
    ("shard", pa.string()), ("shard_index", pa.int32()),
    ("status", pa.string()), ("error", pa.string()), ("attempt", pa.int32()),
    ("teacher", pa.string()), ("teacher_version", pa.string()), ("weights_sha256", pa.string()),
    ("config_hash", pa.string()), ("run_key", pa.string()), ("code_version", pa.string()),
    ("codec", pa.string()), ("quant", pa.string()),  # JSON {array: [dtype, scale, offset]}
    ("components", pa.string()),
    ("valid_d1", pa.float32()), ("valid_d2", pa.float32()), ("valid_flow", pa.float32()),
    ("d1_min", pa.float32()), ("d1_max", pa.float32()), ("d2_min", pa.float32()), ("d2_max", pa.float32()),
    ("u_min", pa.float32()), ("u_max", pa.float32()), ("v_min", pa.float32()), ("v_max", pa.float32()),
    ("clipped", pa.int64()),
    ("seconds_teacher", pa.float32()), ("seconds_total", pa.float32()),
    ("device", pa.string()), ("worker", pa.string()), ("committed_at", pa.float64()),
])
SHARD_SCHEMA = pa.schema([
    ("shard", pa.string()), ("sha256", pa.string()), ("bytes", pa.int64()), ("samples", pa.int32()),
    ("codec", pa.string()), ("committed_at", pa.float64()),
])


def inside(labels_dir: str | Path, rel: str) -> Path:
    """Absolute path of manifest path ``rel``; DataError if it is absolute or resolves outside LABELS
    (distill.labels.within, symlinks followed)."""
    return within(labels_dir, rel, Path(labels_dir) / "manifest", "shard", "the labels folder")


def label_set_problem(labels_dir: str | Path) -> str | None:
    """Why ``labels_dir`` is not a labels folder written by ``distill generate`` (None when it is one).

    A folder counts once its manifest holds something: a CURRENT pointer, a compacted table or a fragment.
    Whether those files are intact is :meth:`Manifest.read`'s concern (DataError naming the file).
    """
    p = Path(labels_dir)
    if not p.exists():
        return "does not exist"
    if not p.is_dir():
        return "is a file, not a labels folder"
    kitti = any((p / d).is_dir() for d in ("data_scene_flow", "data_scene_flow_multiview", "training", "testing"))
    what = "a KITTI tree" if kitti else "a folder"
    m = p / "manifest"
    if not m.is_dir():
        return f"is {what}, not a labels folder (no manifest/; distill generate writes one)"
    if not ((m / "CURRENT").exists() or any(m.glob("samples-*.parquet"))
            or any((m / "fragments").glob("*.samples.parquet"))):
        return "is not a labels folder yet: its manifest/ holds no committed samples"
    return None


def _write_table(table: pa.Table, path: Path) -> None:
    meta = dict(table.schema.metadata or {})
    meta[_META_KEY] = str(SCHEMA_VERSION).encode()
    table = table.replace_schema_metadata(meta)
    with atomic_path(path) as tmp:
        pq.write_table(table, str(tmp), compression="zstd", write_page_checksum=True)
        fault_point("parquet-write")


def _write_current(path: Path, gen: int) -> None:
    """CURRENT names the committed generation; replacing it is the commit point of a compaction."""
    write_text_atomic(path, json.dumps({"schema_version": SCHEMA_VERSION, "generation": gen}))


def _version_of(t: pa.Table, path: Path) -> int:
    """The table's schema version from its metadata; DataError unless this distill reads it."""
    raw = (t.schema.metadata or {}).get(_META_KEY)
    try:
        version = int(raw) if raw is not None else None
    except ValueError:
        version = None
    if version not in READABLE_VERSIONS:
        shown = raw.decode(errors="replace") if raw is not None else None
        raise DataError(path, f"manifest schema version {shown} is not {SCHEMA_VERSION}; "
                              "this version of distill cannot read it (regenerate or use the matching distill)")
    return version


def _read_table(path: Path, schema: pa.Schema) -> pa.Table:
    """The table at ``path`` with ``schema``'s columns; DataError for anything but a readable manifest table.
    FileNotFoundError passes through: a concurrent compaction removes files (Manifest.read reads again)."""
    try:
        t = pq.read_table(path, page_checksum_verification=True)
        t.validate(full=True)  # e.g. strings that are not UTF-8, which would fail later, in to_pylist
    except FileNotFoundError:
        raise
    except (OSError, pa.ArrowException, ValueError) as e:
        raise DataError(path, f"not a readable Parquet file ({e})") from e
    version = _version_of(t, path)
    for name, since in ADDED_COLUMNS.items():  # a column a newer schema added: null in older tables
        if version < since and name in schema.names and name not in t.schema.names:
            t = t.append_column(pa.field(name, schema.field(name).type), pa.nulls(len(t), schema.field(name).type))
    missing = [n for n in schema.names if n not in t.schema.names]
    if missing:
        raise DataError(path, f"manifest lacks columns {missing}")
    try:
        t = t.select(schema.names).cast(schema)
    except (pa.ArrowException, ValueError, TypeError) as e:
        raise DataError(path, f"manifest columns of the wrong type ({e})") from e
    for name in _REQUIRED[schema.names[0]]:
        if t.column(name).null_count:
            raise DataError(path, f"manifest rows without a {name}")
    if schema is SAMPLE_SCHEMA:
        _check_ok_rows(t, path)
    return t


def _check_ok_rows(t: pa.Table, path: Path) -> None:
    """DataError when an ok row does not say where its labels are (a shard and an index in it)."""
    ok = pc.equal(t.column("status"), "ok")
    for name in ("shard", "shard_index"):
        if pc.any(pc.and_(ok, pc.is_null(t.column(name)))).as_py():
            raise DataError(path, f"ok rows without a {name}")


def _latest(tables: Iterable[pa.Table], key: str, schema: pa.Schema) -> pa.Table:
    """Union of tables keeping, per ``key``, the row with the greatest committed_at (later file wins ties)."""
    best: dict[str, dict] = {}
    for t in tables:
        for row in t.to_pylist():
            old = best.get(row[key])
            if old is None or row["committed_at"] >= old["committed_at"]:
                best[row[key]] = row
    rows = sorted(best.values(), key=lambda r: r[key])
    return pa.Table.from_pylist(rows, schema=schema)


class Manifest:
    """Reader and single writer of LABELS/manifest (the writer must hold distill.labels.lock.LabelsLock)."""

    def __init__(self, labels_dir: str | Path) -> None:
        self.root = Path(labels_dir)
        self.dir = self.root / "manifest"
        self.frag_dir = self.dir / "fragments"

    def exists(self) -> bool:
        return (self.dir / "CURRENT").is_file() or any(self.frag_dir.glob("*.samples.parquet"))

    def _current(self) -> int | None:
        cur = self.dir / "CURRENT"
        if not cur.is_file():
            self._check_lost_current(cur)
            return None
        try:
            info = json.loads(cur.read_text())
            gen = int(info["generation"])
            version = int(info["schema_version"])
        except (ValueError, KeyError, TypeError) as e:
            raise DataError(cur, f"unreadable manifest pointer ({e})") from e
        if version not in READABLE_VERSIONS:
            raise DataError(cur, f"manifest schema version {version} is not {SCHEMA_VERSION}; "
                                 "this version of distill cannot read it")
        return gen

    def _check_lost_current(self, cur: Path) -> None:
        """DataError when CURRENT is gone but a compacted table holds samples no fragment has.

        Compaction writes its tables from the fragments before it writes CURRENT, so a crash in between
        leaves tables whose ids are all still in fragments: that state reads as the fragments alone. A
        table holding other ids was committed, and only a deleted CURRENT makes it unreachable.
        """
        tables = sorted(self.dir.glob("samples-*.parquet"))
        if not tables:
            return
        frag_ids: set[str] = set()
        for frag in self.frag_dir.glob("*.samples.parquet"):
            frag_ids.update(_read_table(frag, SAMPLE_SCHEMA).column("sample_id").to_pylist())
        for t in tables:
            lost = set(_read_table(t, SAMPLE_SCHEMA).column("sample_id").to_pylist()) - frag_ids
            if lost and cur.is_file():  # a compaction wrote it (and removed its fragments) meanwhile: read again
                raise FileNotFoundError(f"{cur} appeared while reading")
            if lost:
                raise DataError(cur, f"is missing, but {t.name} holds {len(lost)} committed samples: the "
                                     f"manifest's commit point was deleted (distill manifest repair "
                                     f"{self.root} restores it)")

    def restore_current(self) -> int | None:
        """Point a lost or garbage CURRENT (not JSON naming a generation, or naming one whose tables are gone) at
        the newest generation whose two tables read; its number (None: CURRENT holds, or no generation reads).

        The caller holds the lock. Fragments committed after that compaction are read on top of it, as always.
        A CURRENT of a schema version this distill does not read is left as it is.
        """
        cur = self.dir / "CURRENT"
        if cur.is_file() and not self._current_is_garbage(cur):
            return None
        gens = sorted((int(p.stem.split("-")[1]) for p in self.dir.glob("samples-*.parquet")
                       if p.stem.split("-")[1].isdigit()), reverse=True)
        for gen in gens:
            try:
                _read_table(self.dir / f"samples-{gen}.parquet", SAMPLE_SCHEMA)
                _read_table(self.dir / f"shards-{gen}.parquet", SHARD_SCHEMA)
            except (DataError, FileNotFoundError):
                continue
            _write_current(cur, gen)
            return gen
        return None

    def _current_is_garbage(self, cur: Path) -> bool:
        try:
            info = json.loads(cur.read_text())
            gen, version = int(info["generation"]), int(info["schema_version"])
        except (ValueError, KeyError, TypeError):  # UnicodeDecodeError is a ValueError
            return True
        return version in READABLE_VERSIONS and not (self.dir / f"samples-{gen}.parquet").is_file()

    def read(self) -> tuple[pa.Table, pa.Table]:
        """(samples, shards): the committed state, one row per sample id, shards referenced by some row.

        Safe while a writer commits and compacts: a file this read listed that a compaction then removed (a
        folded fragment, an older generation) makes it read again, and the next read sees the new generation.
        """
        for _ in range(READ_ATTEMPTS - 1):
            try:
                return self._read_once()
            except FileNotFoundError:
                continue
        try:
            return self._read_once()
        except FileNotFoundError as e:  # not a compaction: a file the manifest names is gone
            raise DataError(self.dir, f"a manifest file is missing ({e})") from e

    def _read_once(self) -> tuple[pa.Table, pa.Table]:
        gen = self._current()
        samples, shards = [], []
        if gen is not None:
            samples.append(_read_table(self.dir / f"samples-{gen}.parquet", SAMPLE_SCHEMA))
            shards.append(_read_table(self.dir / f"shards-{gen}.parquet", SHARD_SCHEMA))
        for frag in sorted(self.frag_dir.glob("*.samples.parquet"), key=lambda p: p.stat().st_mtime_ns):
            samples.append(_read_table(frag, SAMPLE_SCHEMA))
        for frag in sorted(self.frag_dir.glob("*.shards.parquet"), key=lambda p: p.stat().st_mtime_ns):
            shards.append(_read_table(frag, SHARD_SCHEMA))
        s = _latest(samples, "sample_id", SAMPLE_SCHEMA)
        used = {x for x in s.column("shard").to_pylist() if x}
        sh = _latest(shards, "shard", SHARD_SCHEMA)
        sh = sh.filter(pa.array([x in used for x in sh.column("shard").to_pylist()], type=pa.bool_()))
        for rel in used:
            inside(self.root, rel)
        check_row_paths(s.select(["sample_id", "kitti_root", *IMAGE_KEYS]).to_pylist(), self.root)
        return s, sh

    def commit(self, rows: list[Mapping], shard: Mapping | None = None, name: str = "task") -> None:
        """Commit one task's sample rows (and its shard row, whose file must already be in place)."""
        self.frag_dir.mkdir(parents=True, exist_ok=True)
        now = time.time()
        tag = f"{name}.{uuid.uuid4().hex[:8]}"
        if shard is not None:
            inside(self.root, shard["shard"])
            _write_table(pa.Table.from_pylist([{**shard, "committed_at": now}], schema=SHARD_SCHEMA),
                         self.frag_dir / f"{tag}.shards.parquet")
        fault_point("commit")
        table = pa.Table.from_pylist([{**r, "committed_at": now} for r in rows], schema=SAMPLE_SCHEMA)
        _write_table(table, self.frag_dir / f"{tag}.samples.parquet")

    def compact(self, drop: Iterable[str] = ()) -> None:
        """Fold fragments into a new generation (atomic via CURRENT); ``drop`` removes sample ids."""
        samples, shards = self.read()
        drop = set(drop)
        if drop:
            samples = samples.filter(pa.array([x not in drop for x in samples.column("sample_id").to_pylist()]))
            used = {x for x in samples.column("shard").to_pylist() if x}
            shards = shards.filter(pa.array([x in used for x in shards.column("shard").to_pylist()], type=pa.bool_()))
        old = self._current()
        gen = (old or 0) + 1
        frags = list(self.frag_dir.glob("*.parquet"))
        self.dir.mkdir(parents=True, exist_ok=True)
        _write_table(samples, self.dir / f"samples-{gen}.parquet")
        _write_table(shards, self.dir / f"shards-{gen}.parquet")
        fault_point("compact")
        _write_current(self.dir / "CURRENT", gen)
        fault_point("compact-current")
        for p in frags:
            p.unlink(missing_ok=True)
        # also what a crash left: older generations and temporary files (the caller holds the lock)
        for p in [*self.dir.glob("samples-*.parquet"), *self.dir.glob("shards-*.parquet")]:
            if p.name not in (f"samples-{gen}.parquet", f"shards-{gen}.parquet"):
                p.unlink(missing_ok=True)
        for p in [*self.dir.glob(".*.tmp-*"), *self.frag_dir.glob(".*.tmp-*")]:
            p.unlink(missing_ok=True)
