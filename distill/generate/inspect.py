"""``distill manifest show|stats|verify``: plain functions over a LABELS folder."""

from __future__ import annotations

from collections import Counter
from collections.abc import Sequence
from pathlib import Path

from distill.labels.errors import DataError
from distill.labels.journal import REPAIRED, read_journal, resume_command, unfinished
from distill.labels.manifest import Manifest, inside, label_set_problem
from distill.labels.shard import IMAGE_KEYS, open_shard, read_labels, sha256_file, verify_shard
from distill.labels.store import LabelStore, row_quant
from distill.labels.tree import image_path, recorded_hashes, tree_problem

SHOW_COLUMNS = ("sample_id", "source", "status", "shard", "shard_index", "valid_d1", "valid_d2", "valid_flow",
                "error")


def show(labels: Path, split: str | None = None, sequences: Sequence[int] | None = None, source: str | None = None,
         status: str | None = None) -> list[dict]:
    """Manifest rows (all columns) matching the filters."""
    return LabelStore(labels).table(split=split, sequences=sequences, source=source, status=status).to_pylist()


def _mean(xs: list) -> float | None:
    xs = [x for x in xs if x is not None]
    return sum(xs) / len(xs) if xs else None


def stats(labels: Path) -> dict:
    """Counts per split/source/status, bytes, valid fractions, value ranges, throughput."""
    store = LabelStore(labels)
    rows = store.table(status=None).to_pylist()
    shards = store.shards().to_pylist()
    ok = [r for r in rows if r["status"] == "ok"]
    out: dict = {
        "labels": str(labels), "samples": len(rows), "ok": len(ok), "failed": len(rows) - len(ok),
        "by_split_source_status": [{"split": k[0], "source": k[1], "status": k[2], "samples": n}
                                   for k, n in sorted(Counter((r["split"], r["source"], r["status"])
                                                              for r in rows).items())],
        "shards": len(shards), "bytes": sum(s["bytes"] for s in shards),
        "bytes_per_sample": (sum(s["bytes"] for s in shards) / len(ok)) if ok else None,
        "codecs": sorted({s["codec"] for s in shards}),
    }
    comps = {}
    for c, lo, hi in (("d1", "d1_min", "d1_max"), ("d2", "d2_min", "d2_max"), ("u", "u_min", "u_max"),
                      ("v", "v_min", "v_max")):
        vals_lo = [r[lo] for r in ok if r[lo] is not None]
        vals_hi = [r[hi] for r in ok if r[hi] is not None]
        comp = "flow" if c in "uv" else c
        comps[c] = {"valid_fraction_mean": _mean([r[f"valid_{comp}"] for r in ok]),
                    "min": min(vals_lo) if vals_lo else None, "max": max(vals_hi) if vals_hi else None}
    out["components"] = comps
    t_teacher = _mean([r["seconds_teacher"] for r in ok])
    t_total = _mean([r["seconds_total"] for r in ok])
    out["throughput"] = {"seconds_teacher_per_sample": t_teacher, "seconds_total_per_sample": t_total,
                         "samples_per_s_per_worker": (1 / t_total) if t_total else None}
    return out


def shard_problems(labels: Path, rel: str, meta: dict | None, srows: list[dict], read_back: bool = True) -> list[str]:
    """What is wrong with shard ``rel`` (shard-table row ``meta``) that ``srows`` refer to; empty when intact.

    Checks presence, size and sha256 against the manifest, the HDF5 chunk checksums and, with ``read_back``,
    that every row's labels decode.
    """
    try:
        path = inside(labels, rel)
    except DataError as e:
        return [str(e)]
    problems = []
    if meta is None:
        problems.append(f"{rel}: referenced by {len(srows)} rows but not in the shard table")
    if not path.is_file():
        return [*problems, f"{path}: shard file is missing ({len(srows)} samples)"]
    if meta is not None:
        if path.stat().st_size != meta["bytes"]:
            problems.append(f"{path}: size {path.stat().st_size} bytes, manifest says {meta['bytes']}")
        if sha256_file(path) != meta["sha256"]:
            problems.append(f"{path}: sha256 differs from the manifest (file changed or corrupt)")
        if problems:  # known damaged: not handed to HDF5, which can crash on a damaged heap
            return problems
    _, chunk_problems = verify_shard(path)
    problems += chunk_problems
    if read_back and not chunk_problems:
        with open_shard(path) as f:
            for r in srows:
                try:
                    read_labels(f, int(r["shard_index"]), r["sample_id"],
                                quant=row_quant(r.get("quant"), labels, r["sample_id"]))
                except (DataError, OSError) as e:
                    problems.append(f"{r['sample_id']}: does not read back: {e}")
    return problems


def _resume_root(journal: dict | None, rows: list[dict]) -> str | None:
    """The --root an unfinished repair was given, when the tree its rows record is gone (it moved)."""
    if journal is None or not journal["root"]:
        return None
    named = set(journal["samples"])
    gone = any(not Path(r["kitti_root"] or "").is_dir() for r in rows if r["sample_id"] in named)
    return journal["root"] if gone else None


def image_problems(rows: list[dict], labels: Path, tree: Path | None, hashes: bool) -> tuple[list[str], list[str]]:
    """(problems, notes) of the ok rows' input images (a failed row's are never read): every path inside its KITTI
    root, symlinks followed (distill.labels.tree.image_path); with ``tree`` or ``hashes``, the images under
    ``tree`` (None: each row's recorded root) are the labelled files, by size, and with ``hashes`` by sha256 where
    the rows record it."""
    problems, inside_rows = [], []
    for r in (r for r in rows if r["status"] == "ok"):
        try:
            for k in IMAGE_KEYS:
                if r.get(k):
                    image_path(r, k, tree, labels)
            inside_rows.append(r)
        except DataError as e:
            problems.append(e.problem)
    notes = []
    if tree is not None or hashes:
        ok = inside_rows
        found = tree_problem(ok, tree, labels, hashes)
        if found is not None:
            recorded, what = found
            where = f"--root {tree}" if tree is not None else recorded
            problems.append(f"{where}: not the images {labels} was labelled from: {what}")
        unhashed = sum(1 for r in ok if not recorded_hashes(r))
        if hashes and unhashed:
            notes.append(f"--hash: {unhashed} of {len(ok)} samples record no content hash (labelled under manifest "
                         "schema 3 or older): their images were compared by size only")
    return problems, notes


def verify(labels: Path, read_back: bool = True, tree: Path | None = None, hashes: bool = False) -> dict:
    """Every shard present with its sha256 and intact chunks, every ok row readable, no orphans or duplicates,
    no unfinished repair and no sample whose shard a repair removed; every row's image paths inside its KITTI
    root, and with ``tree`` (another root for the images) or ``hashes`` (compare sha256 too) the images the
    labelled files (:func:`image_problems`). ``labelled``, ``unlabelled`` (their shard is missing or damaged)
    and ``failed`` (recorded failures, retried by generate) count the samples; ``notes`` says what was not
    checked."""
    labels = Path(labels)
    problems: list[str] = []
    empty = {"labels": str(labels), "ok": False, "notes": [], "shards": 0, "samples": 0, "labelled": 0, "unlabelled": 0,
             "failed": 0, "repair_unfinished": False}
    if not labels.is_dir():  # a typo must not verify as an empty, healthy label set
        return {**empty, "problems": [f"{labels}: {label_set_problem(labels)}"]}
    journal = read_journal(labels)
    try:
        samples, shards = Manifest(labels).read()
    except DataError as e:
        found = [unfinished(labels, journal)] if journal is not None else []
        return {**empty, "problems": [*found, str(e)], "repair_unfinished": journal is not None}
    rows = samples.to_pylist()
    root = _resume_root(journal, rows)
    if journal is not None:
        problems.append(unfinished(labels, journal, root))
    ids = [r["sample_id"] for r in rows]
    for sid, n in Counter(ids).items():
        if n > 1:
            problems.append(f"duplicate sample id {sid} ({n} rows)")
    by_shard: dict[str, list[dict]] = {}
    why: Counter[str] = Counter()  # reason -> unlabelled samples
    for r in rows:
        if r["status"] == "ok":
            if not r["shard"]:
                problems.append(f"{r['sample_id']}: status ok but no shard")
                why["no shard"] += 1
                continue
            by_shard.setdefault(r["shard"], []).append(r)
        elif (r["error"] or "").startswith(REPAIRED):
            why["a repair removed their damaged shard"] += 1
    shard_rows = {s["shard"]: s for s in shards.to_pylist()}
    for rel, srows in sorted(by_shard.items()):
        found = shard_problems(labels, rel, shard_rows.get(rel), srows, read_back)
        if found:
            missing = any("shard file is missing" in p for p in found)
            why["their shard is missing" if missing else "their shard is damaged"] += len(srows)
        problems += found
    used = {inside(labels, rel) for rel in by_shard if not rel.startswith("/")}
    shard_dir = labels / "shards"
    if shard_dir.is_dir():
        for p in sorted(shard_dir.rglob("*.h5")):
            if p.resolve() not in used:
                problems.append(f"{p}: orphan shard (no manifest row refers to it)")
    unlabelled = sum(why.values())
    if unlabelled:
        reasons = "; ".join(f"{n}: {w}" if len(why) > 1 else w for w, n in sorted(why.items()))
        problems.append(f"{unlabelled} samples unlabelled ({reasons}): run `{resume_command(labels, root)}`")
    failed = sum(1 for r in rows if r["status"] != "ok") - why["a repair removed their damaged shard"]
    found, notes = image_problems(rows, labels, tree, hashes)
    problems += found
    return {"labels": str(labels), "ok": not problems, "problems": problems, "notes": notes, "shards": len(by_shard),
            "samples": len(rows), "labelled": len(rows) - failed - unlabelled, "unlabelled": unlabelled,
            "failed": failed, "repair_unfinished": journal is not None}
