"""``distill manifest repair LABELS``: bring a damaged label set back to what an undamaged run holds.

A repair is a transaction: before it changes a file it writes the journal ``LABELS/REPAIR``
(distill.labels.journal); before it changes a row or a shard it names there the shards it rebuilds and their
samples; it removes the journal last, once every one of those samples is labelled again in an intact shard.
Until then ``verify`` fails; a rerun of ``repair`` or of ``generate`` finishes it (a relabelling that fails,
e.g. from a wrong root, leaves the journal). On an intact set the journal names nothing and is removed.

1. A lost or garbage ``manifest/CURRENT`` is pointed again at the newest generation whose tables read, and a
   shard table that does not read is rebuilt from the shard files (distill.labels.rebuild); a sample table
   that does not read is named, with the files to remove and what then labels the set again.
2. Every shard is checked as ``manifest verify`` checks it (presence, size, sha256, chunk checksums, read-back).
   The rows of a damaged shard become ``failed`` rows naming the damage, and the shard file is removed,
   as are orphan shards (files no row refers to).
3. The affected samples are labelled again by ``generate``, with the teacher, split, root and options the
   rows record: the run's configuration is rebuilt and must give the rows' run key, so the new labels are
   those of an undamaged run. A moved tree is given with ``--root``; one whose images are not those the rows
   were labelled from is refused (distill.labels.tree). A configuration that cannot be rebuilt (teacher options or
   weights the rows do not record, a root that moved and no --root) is reported with the samples it leaves;
   running the original ``distill generate`` command relabels them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from distill.generate.inspect import shard_problems, verify
from distill.generate.journal import commit_repair, repaired_ids
from distill.labels.errors import ConfigError, DataError, WriteError
from distill.labels.faults import fault_point
from distill.labels.journal import REPAIRED, read_journal, write_journal
from distill.labels.lock import LabelsLock
from distill.labels.manifest import Manifest, inside
from distill.labels.rebuild import rebuild_shard_tables
from distill.labels.tree import check_tree


@dataclass
class RepairResult:
    """What a repair found and did (with dry_run: would do)."""

    labels: str
    restored_generation: int | None = None
    rebuilt: list[str] = field(default_factory=list)  # shard tables that did not read, rebuilt from the shard files
    damaged: dict[str, str] = field(default_factory=dict)  # shard -> its first problem
    marked: int = 0  # samples of damaged shards, marked failed for relabelling
    removed: list[str] = field(default_factory=list)  # shard files deleted: the damaged ones and orphans
    relabelled: int = 0
    pending: list[str] = field(default_factory=list)  # what must still be relabelled, and how
    notes: list[str] = field(default_factory=list)
    ok: bool = False  # verify passes afterwards
    resumed: bool = False  # an unfinished repair's journal was found and this run finished or continued it
    committed: bool = False  # the journal is removed: every sample it named is labelled in an intact shard

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def _damaged(labels: Path, manifest: Manifest) -> tuple[dict[str, str], list[dict]]:
    """(shard -> problem, rows of the damaged shards) over every ok row's shard."""
    samples, shards = manifest.read()
    meta = {r["shard"]: r for r in shards.to_pylist()}
    by_shard: dict[str, list[dict]] = {}
    for r in samples.to_pylist():
        if r["status"] == "ok" and r["shard"]:
            by_shard.setdefault(r["shard"], []).append(r)
    damaged, rows = {}, []
    for rel, srows in sorted(by_shard.items()):
        problems = shard_problems(labels, rel, meta.get(rel), srows)
        if problems:
            damaged[rel] = problems[0]
            rows += srows
    return damaged, rows


def _orphans(labels: Path, manifest: Manifest) -> list[Path]:
    used = {inside(labels, r) for r in manifest.read()[1].column("shard").to_pylist()}
    shard_dir = labels / "shards"
    return sorted(p for p in shard_dir.rglob("*.h5") if p.resolve() not in used) if shard_dir.is_dir() else []


def _mark_failed(manifest: Manifest, rows: list[dict], damaged: dict[str, str]) -> None:
    """Commit the rows of damaged shards as failed (no shard): generate labels them again."""
    failed = []
    for r in rows:
        r = {k: v for k, v in r.items() if k != "committed_at"}
        r.update(status="failed", error=f"{REPAIRED}: {damaged[r['shard']]}", shard=None, shard_index=None)
        failed.append(r)
    manifest.commit(failed, name="repair")


def _relabel(labels: Path, root: Path | None, workers: int, log: Callable[[str], None]) -> tuple[int, list[str]]:
    """Generate again every group of rows the repair marked; (samples relabelled, what is left and why)."""
    from distill.generate.run import generate

    rows = [r for r in Manifest(labels).read()[0].to_pylist()
            if r["status"] == "failed" and (r["error"] or "").startswith(REPAIRED)]
    groups: dict[tuple, list[dict]] = {}
    for r in rows:
        groups.setdefault((r["split"], r["teacher"], r["run_key"], r["kitti_root"]), []).append(r)
    done, pending = 0, []
    for (split, teacher, run_key, kitti_root), grp in sorted(groups.items()):
        tree = Path(root) if root is not None else Path(kitti_root)
        what = f"{len(grp)} {split} samples of teacher {teacher}"
        try:
            check_tree(grp, root, labels)  # relabel from the tree the rows were labelled from (moved or not) only
            cfg = _rebuilt_config(labels, tree, split, teacher, run_key, sorted({r["seq"] for r in grp}), workers)
        except (ConfigError, DataError) as e:
            pending.append(f"{what}: {e}")
            continue
        log(f"relabelling {what} from {tree}")
        try:
            res = generate(cfg, quiet=True)
        except (ConfigError, DataError) as e:  # e.g. the label set also holds another configuration's rows
            pending.append(f"{what}: {e}")
            continue
        done += res.done
        if res.failed:
            pending.append(f"{what}: {res.failed} failed again ({'; '.join(res.errors[:3])})")
    return done, pending


def _rebuilt_config(labels: Path, tree: Path, split: str, teacher: str, run_key: str, seqs: list[int],
                    workers: int):
    """The GenerateConfig that gives ``run_key`` (store_images is not a row column: both are tried)."""
    from distill.generate.plan import GenerateConfig
    from distill.generate.run import provenance

    if not tree.is_dir():
        raise ConfigError(f"the KITTI root the rows record, {tree}, is not there; pass --root")
    for store_images in (False, True):
        cfg = GenerateConfig(root=tree, split=split, teacher=teacher, out=labels, sequences=tuple(seqs),
                             workers=workers, store_images=store_images)
        if provenance(cfg).run_key == run_key:
            return cfg
    raise ConfigError(f"teacher {teacher} with its default options does not give the rows' configuration "
                      f"(run key {run_key}); run the original distill generate command to relabel them")


def repair(labels: str | Path, root: str | Path | None = None, workers: int = 0, dry_run: bool = False,
           log: Callable[[str], None] = lambda s: None) -> RepairResult:
    """Repair ``labels`` (see the module docstring); ``dry_run`` only reports what is damaged."""
    labels = Path(labels)
    res = RepairResult(str(labels))
    manifest = Manifest(labels)
    with LabelsLock(labels):
        if dry_run:
            return _dry_run(labels, manifest, res)
        journal = read_journal(labels)
        res.resumed = journal is not None
        given = str(Path(root).resolve()) if root is not None else (journal or {}).get("root")
        # the intent, durable before CURRENT or a table is rewritten; the shards and samples follow once known
        write_journal(labels, (journal or {}).get("shards", []), (journal or {}).get("samples", []), given)
        res.restored_generation = manifest.restore_current()
        if res.restored_generation is not None:
            log(f"restored manifest/CURRENT: generation {res.restored_generation}")
        try:
            res.rebuilt = rebuild_shard_tables(labels)
            res.damaged, rows = _damaged(labels, manifest)
        except WriteError:
            raise
        except DataError as e:
            res.notes.append(manifest_file_advice(labels, e))
            return res
        for p in res.rebuilt:
            log(f"rebuilt {p} from the shard files")
        for why in res.damaged.values():
            log(f"damaged: {why}")
        waiting = repaired_ids(manifest.read()[0])
        write_journal(labels, [*res.damaged, *(journal or {}).get("shards", [])],
                      [*(r["sample_id"] for r in rows), *waiting, *(journal or {}).get("samples", [])], given)
        fault_point("repair-journal")
        if rows:
            _mark_failed(manifest, rows, res.damaged)
            res.marked = len(rows)
        fault_point("repair-marked")
        manifest.compact()
        for p in _orphans(labels, manifest):  # the damaged shards, now unreferenced, and crash leftovers
            res.removed.append(str(p.relative_to(labels)))
            p.unlink(missing_ok=True)
    res.relabelled, res.pending = _relabel(labels, Path(root) if root else None, workers, log)
    with LabelsLock(labels):
        res.committed = commit_repair(labels, manifest)
    res.ok = verify(labels)["ok"] and not res.pending
    return res


def _dry_run(labels: Path, manifest: Manifest, res: RepairResult) -> RepairResult:
    if read_journal(labels) is not None:
        res.notes.append("a repair is unfinished (LABELS/REPAIR); this repair finishes it")
    try:
        res.damaged, rows = _damaged(labels, manifest)
    except DataError as e:  # a lost CURRENT: the repair restores it before it can look at the shards
        res.notes.append(f"{e}; the repair restores it first, then checks the shards")
        return res
    res.marked = len(rows)
    res.removed = [str(p.relative_to(labels)) for p in _orphans(labels, manifest)]
    return res


def manifest_file_advice(labels: Path, e: DataError) -> str:
    """What to do about a manifest file that does not read and that the repair cannot rebuild (sample tables)."""
    path = Path(getattr(e, "path", "") or "")
    name = path.name
    if name.endswith(".samples.parquet"):
        then = (f"; then `distill manifest repair {labels}` removes the shard its rows named, and the original "
                "`distill generate` command labels those samples again")
    elif name.startswith("samples-"):
        then = (f" and {path.with_name(name.replace('samples-', 'shards-'))} and manifest/CURRENT; then the original "
                "`distill generate` command labels the set again (and removes the shards no row names)")
    else:
        return f"{e}: the repair cannot rebuild it"
    return f"{e}: remove {path}{then}"
