"""``distill generate`` as a plain function: plan, refuse or resume, run the tasks, commit, compact.

Usage from Python::

    from distill.generate import GenerateConfig, generate
    result = generate(GenerateConfig(root=Path("kitti"), split="multiview", teacher="opencv", out=Path("labels")))
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

from distill.generate.engine import execute, where
from distill.generate.journal import commit_repair
from distill.generate.plan import (
    GenerateConfig,
    Provenance,
    check_batch_memory,
    check_config,
    estimate_bytes,
    sample_task,
    shard_tasks,
)
from distill.labels.errors import ConfigError
from distill.labels.journal import read_journal
from distill.labels.lock import LabelsLock
from distill.labels.manifest import Manifest, inside
from distill.labels.shard import sha256_file
from distill.progress import progress


@dataclass
class GenerateResult:
    """What a run did (or, with dry_run, would do); ``plan`` is what --dry-run prints."""

    plan: dict
    done: int = 0
    failed: int = 0
    written: int = 0
    seconds: float = 0.0
    errors: list[str] = field(default_factory=list)

    @property
    def nothing_to_do(self) -> bool:
        return self.plan["to_do"] == 0


def provenance(cfg: GenerateConfig) -> Provenance:
    """Provenance of this run; builds the label source in the client once to read its info and config hash."""
    from distill.generate.worker import load_teacher
    from distill.version import __version__

    teacher = load_teacher(cfg.teacher, dict(cfg.teacher_kwargs), "cpu")
    info = teacher.info()
    return Provenance(info.name, cfg.teacher, info.version, info.weights_sha256, teacher.config_hash(),
                      cfg.filters.name, cfg.store_images, __version__)


def _state(cfg: GenerateConfig, prov: Provenance) -> dict:
    from distill.kitti import list_samples, past_the_end
    from distill.kitti.sequences import check_selection

    listed = list_samples(cfg.root, cfg.split, usable_only=False)
    if cfg.sequences is not None:
        check_selection(cfg.sequences, {s.seq for s in listed}, "--sequences", f"the {cfg.split} split of {cfg.root}")
        wanted = set(cfg.sequences)
        listed = [s for s in listed if s.seq in wanted]
    samples = [sample_task(s) for s in listed if not s.problems]
    # samples discovery found unusable (a missing or broken file): recorded as failed, naming the file
    past = past_the_end(listed)
    unusable = [(sample_task(s), "; ".join(s.problems)) for s in listed if s.problems and s.sample_id not in past]
    table, shards = Manifest(cfg.out).read()
    rows = {r["sample_id"]: r for r in table.to_pylist()}
    ids = {s.sample_id for s in samples}
    foreign = sorted({(r["teacher"], r["teacher_version"], r["config_hash"], r["codec"]) for r in rows.values()
                      if r["split"] == cfg.split and r["run_key"] != prov.run_key and r["status"] == "ok"})
    # labels of another configuration: those of the selected samples are replaced, the others dropped
    selected = ids | {s.sample_id for s, _ in unusable}
    other = [r for r in rows.values() if r["split"] == cfg.split and r["run_key"] != prov.run_key]
    replace = sorted(r["sample_id"] for r in other if r["sample_id"] in selected and r["status"] == "ok")
    drop = sorted(r["sample_id"] for r in other if r["sample_id"] not in selected and r["status"] == "ok")
    intact = _intact_shards(cfg.out, shards)
    done = [s for s in samples if (r := rows.get(s.sample_id)) and r["status"] == "ok"
            and r["run_key"] == prov.run_key and r["inputs"] == s.inputs and r["shard"] in intact]
    done_ids = {s.sample_id for s in done}
    todo = [s for s in samples if s.sample_id not in done_ids]
    mine = {r["shard"] for r in rows.values() if r["run_key"] == prov.run_key and r["shard"]}
    sh = [r for r in shards.to_pylist() if r["shard"] in mine]
    per_sample = sum(r["bytes"] for r in sh) / sum(r["samples"] for r in sh) if sh else None
    return dict(samples=samples, rows=rows, ids=ids, foreign=foreign, done=done, todo=todo, per_sample=per_sample,
                unusable=unusable, replace=replace, drop=drop, other_selected=sorted(
                    r["sample_id"] for r in other if r["sample_id"] in selected))


_SHA: dict[tuple[str, int, int, int], str] = {}  # (path, inode, size, mtime_ns) -> sha256, hashed once a process


def _intact_shards(out: Path, shards) -> set[str]:
    """Shards whose file is there with the size and sha256 the manifest recorded, as ``manifest verify`` checks
    them first: the samples of a deleted, truncated or changed shard are labelled again. A file is hashed once per
    process while its inode, size and mtime stay (a run reads the state before and under the lock)."""
    intact = set()
    for r in shards.to_pylist():
        try:
            path = inside(out, r["shard"])
            st = path.stat()
            if st.st_size != r["bytes"]:
                continue
            key = (str(path), st.st_ino, st.st_size, st.st_mtime_ns)
            if key not in _SHA:
                _SHA[key] = sha256_file(path)
            if _SHA[key] == r["sha256"]:
                intact.add(r["shard"])
        except OSError:
            pass
    return intact


def _reads_files(cfg: GenerateConfig) -> bool:
    from distill.teachers.base import reads_files
    from distill.teachers.registry import teacher_class

    return reads_files(teacher_class(cfg.teacher))


def _plan(cfg: GenerateConfig, prov: Provenance, st: dict, tasks: list) -> dict:
    failed_before = sum(1 for s in st["todo"] if (r := st["rows"].get(s.sample_id)) and r["status"] == "failed")
    return {
        "split": cfg.split, "root": str(cfg.root), "out": str(cfg.out), "samples": len(st["samples"]),
        "done": len(st["done"]), "to_do": len(st["todo"]), "unusable": len(st["unusable"]),
        "failed_before": failed_before, "shards": len(tasks),
        "shard_size": cfg.shard_size, "batch_size": cfg.batch_size,
        "estimated_bytes": estimate_bytes(tasks, st["per_sample"], _reads_files(cfg), cfg.store_images),
        "teacher": prov.teacher, "teacher_version": prov.teacher_version, "weights_sha256": prov.weights_sha256,
        "config_hash": prov.config_hash, "run_key": prov.run_key, "codec": prov.codec, "where": where(cfg),
        "conflicting_configs": [list(x) for x in st["foreign"]], "overwrite": cfg.overwrite,
        "replace": len(st["replace"]), "replace_ids": format_ids(st["replace"]),
        "drop": len(st["drop"]), "drop_ids": format_ids(st["drop"]), "drop_unselected": cfg.drop_unselected,
        "refusal": _refusal(cfg, prov, st),
    }


def format_ids(ids: list[str]) -> str:
    """Sample ids exactly, compactly: ``multiview sequences 0-2,5 pairs 0-19; multiview sequences 7 pairs 3``.

    Consecutive sequences with the same pairs share a group; "none" when there are no ids.
    """
    from distill.kitti.sequences import format_sequences

    pairs: dict[tuple[str, int], set[int]] = {}
    for sid in ids:
        split, _, name = sid.rpartition("/")
        seq, _, t = name.partition("_")
        pairs.setdefault((split.rpartition("/")[2], int(seq)), set()).add(int(t))
    groups: list[tuple[str, list[int], frozenset[int]]] = []
    for (split, seq), ts in sorted(pairs.items()):
        last = groups[-1] if groups else None
        if last and last[0] == split and last[2] == frozenset(ts) and last[1][-1] == seq - 1:
            last[1].append(seq)
        else:
            groups.append((split, [seq], frozenset(ts)))
    return "; ".join(f"{split} sequences {format_sequences(seqs)} pairs {format_sequences(ts)}"
                     for split, seqs, ts in groups) or "none"


def _refusal(cfg: GenerateConfig, prov: Provenance, st: dict) -> str | None:
    """Why this run must not go ahead (None when it may): labels of another configuration would be replaced
    without --overwrite, or labels outside the selection dropped without --drop-unselected."""
    if st["foreign"] and not cfg.overwrite:
        return (f"{cfg.out} already holds {cfg.split} labels made with another configuration "
                f"(teacher, version, config hash, codec: {st['foreign'][0]}); this run is "
                f"{prov.teacher} {prov.teacher_version} {prov.config_hash[:12]}. Use another --out, "
                "or --overwrite to replace them")
    if st["drop"] and not cfg.drop_unselected:
        return (f"--overwrite would drop {len(st['drop'])} samples outside the selection that hold labels of "
                f"another configuration ({format_ids(st['drop'])}); select them too, use another --out, or pass "
                "--drop-unselected to drop them")
    return None


def _drop_foreign(cfg: GenerateConfig, st: dict) -> None:
    """--overwrite: remove the rows of another config that this run replaces (and, with --drop-unselected, the
    labels outside the selection), then their unreferenced shards."""
    m = Manifest(cfg.out)
    shards = m.read()[1]
    drop = st["other_selected"] + (st["drop"] if cfg.drop_unselected else [])
    if not drop:
        return
    before = set(shards.column("shard").to_pylist())
    m.compact(drop=drop)
    after = set(m.read()[1].column("shard").to_pylist())
    for rel in before - after:
        inside(cfg.out, rel).unlink(missing_ok=True)


def generate(cfg: GenerateConfig, quiet: bool = False) -> GenerateResult:
    """Run (or with cfg.dry_run, plan) a generate. ConfigError on a conflicting config without --overwrite."""
    check_config(cfg)
    prov = provenance(cfg)
    st = _state(cfg, prov)
    tasks = shard_tasks(st["todo"], cfg, prov)
    check_batch_memory(tasks, cfg.batch_size)
    plan = _plan(cfg, prov, st, tasks)
    if plan["refusal"] and not cfg.dry_run:  # a dry run shows the plan, and the CLI then refuses
        raise ConfigError(plan["refusal"])
    result = GenerateResult(plan)
    repairing = read_journal(cfg.out) is not None  # an unfinished repair: this run finishes it
    if cfg.dry_run or (not tasks and not st["foreign"] and not st["unusable"] and not repairing):
        return result
    created = not Path(cfg.out).exists()
    Path(cfg.out).mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        with LabelsLock(cfg.out):
            st = _state(cfg, prov)  # re-read under the lock: only this process writes from here on
            if st["foreign"]:
                refusal = _refusal(cfg, prov, st)
                if refusal:  # another writer changed the label set since the plan
                    raise ConfigError(refusal)
                _drop_foreign(cfg, st)
                st = _state(cfg, prov)
            tasks = shard_tasks(st["todo"], cfg, prov)
            manifest = Manifest(cfg.out)
            with progress("generate", sum(len(t.samples) for t in tasks), "samples", quiet) as advance:
                def on_result(res) -> None:
                    for r in res.rows:
                        prev = st["rows"].get(r["sample_id"])
                        r["attempt"] = (prev["attempt"] or 0) + 1 if prev and prev["run_key"] == prov.run_key else 1
                    manifest.commit(res.rows, res.shard, name=res.name)
                    n_ok = sum(r["status"] == "ok" for r in res.rows)
                    result.done += n_ok
                    result.failed += len(res.rows) - n_ok
                    result.written += res.shard["bytes"] if res.shard else 0
                    result.errors += [f"{r['sample_id']}: {r['error']}" for r in res.rows if r["status"] != "ok"]
                    advance(len(res.rows))

                execute(tasks, cfg, on_result)
                if st["unusable"]:
                    on_result(_unusable_result(cfg, prov, st["unusable"]))
            manifest.compact()
            _remove_orphans(cfg.out, manifest)
            commit_repair(cfg.out, manifest)
    except BaseException:
        if created:  # a failed start (e.g. an unreachable scheduler) leaves no empty LABELS behind
            _remove_if_empty(Path(cfg.out))
        raise
    result.seconds = time.perf_counter() - t0
    return result


def _remove_if_empty(out: Path) -> None:
    """Remove ``out`` when it holds no file (only empty folders): nothing was committed into it."""
    if out.is_dir() and not any(p.is_file() for p in out.rglob("*")):
        shutil.rmtree(out, ignore_errors=True)


def _unusable_result(cfg: GenerateConfig, prov: Provenance, unusable: list) -> object:
    """Failed rows (no shard) for samples whose input files discovery found missing or broken."""
    from distill.generate.worker import TaskResult, _base_row

    why = {s.sample_id: problems for s, problems in unusable}
    rows = []
    for task in shard_tasks([s for s, _ in unusable], cfg, prov):
        for s in task.samples:
            rows.append({**_base_row(task, s), "error": f"unusable input: {why[s.sample_id]}"})
    return TaskResult("unusable", rows, None)


def _remove_orphans(out: Path, manifest: Manifest) -> None:
    """Delete shard files no row refers to (left by a crash between shard rename and commit) and temp files."""
    used = {inside(out, r) for r in manifest.read()[1].column("shard").to_pylist()}
    shard_dir = Path(out) / "shards"
    if not shard_dir.is_dir():
        return
    for p in shard_dir.rglob("*"):
        if p.is_file() and p.resolve() not in used and (p.suffix == ".h5" or ".tmp-" in p.name):
            p.unlink(missing_ok=True)
    for d in sorted((p for p in shard_dir.rglob("*") if p.is_dir()), reverse=True):
        if not any(d.iterdir()):
            shutil.rmtree(d, ignore_errors=True)
