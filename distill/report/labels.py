"""The page of a label set (``distill generate --out LABELS``): the manifest's facts (teacher, versions, schema
version, counts by status, bytes), coverage per sequence, the proxies' quality against GT wherever GT exists
(``distill.generate.quality``, as ``distill manifest quality`` scores it), a few sample panels
(``distill.viz.sample_figure``) and the failed or relabelled samples with their reasons."""

from __future__ import annotations

import dataclasses
import json
from collections import Counter, defaultdict
from pathlib import Path

from distill.labels.errors import DataError
from distill.report.html import Page

PANELS = 3  # sample panels a page draws unless told otherwise
# the devkit's metric names in distill.metrics.evaluate_sample, in words
METRIC_WORDS = {"disp_occ_0": "D1, all GT", "disp_noc_0": "D1, non-occluded GT", "disp_occ_1": "D2, all GT",
                "disp_noc_1": "D2, non-occluded GT", "flow_occ": "Fl, all GT", "flow_noc": "Fl, non-occluded GT",
                "scene_flow_occ": "SF, all GT", "scene_flow_noc": "SF, non-occluded GT"}
QUALITY_RATES = (("all", "all GT px"), ("all_est", "estimated px"), ("bg", "background"), ("fg", "foreground"))


def is_label_set(path: Path) -> bool:
    return (path / "manifest").is_dir()


def _schema_version(path: Path) -> object:
    cur = path / "manifest" / "CURRENT"
    try:
        return json.loads(cur.read_text(encoding="utf-8")).get("schema_version")
    except (OSError, ValueError, AttributeError):
        from distill.labels.manifest import SCHEMA_VERSION

        return SCHEMA_VERSION


def _distinct(rows: list[dict], key: str) -> str:
    vals = sorted({str(r[key]) for r in rows if r.get(key) is not None})
    return ", ".join(vals) if vals else "–"


def _facts(page: Page, path: Path, rows: list[dict], st: dict) -> None:
    by_status = Counter(r["status"] for r in rows)
    page.facts([
        ("folder", str(path)),
        ("teacher", _distinct(rows, "teacher")), ("source", _distinct(rows, "source")),
        ("teacher version", _distinct(rows, "teacher_version")), ("code version", _distinct(rows, "code_version")),
        ("weights sha256", _distinct(rows, "weights_sha256")), ("manifest schema version", _schema_version(path)),
        ("splits", _distinct(rows, "split")), ("samples", st["samples"]),
        *((f"status {s}", n) for s, n in sorted(by_status.items(), key=lambda kv: (kv[0] != "ok", kv[0]))),
        ("shards", st["shards"]), ("bytes", f"{st['bytes']} ({st['bytes'] / 1e6:.1f} MB)"),
        ("bytes per ok sample", None if st["bytes_per_sample"] is None else round(st["bytes_per_sample"])),
        ("codecs", ", ".join(st["codecs"]) or "–"),
        ("teacher seconds per sample", st["throughput"]["seconds_teacher_per_sample"]),
    ])
    page.h3("counts by split, source and status")
    page.table(["split", "source", "status", "samples"],
               [[c["split"], c["source"], c["status"], c["samples"]] for c in st["by_split_source_status"]])


def coverage(rows: list[dict]) -> list[dict]:
    """Per (split, sequence): samples, ok, failed, the frames t labelled, mean valid fractions of the ok rows."""
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in rows:
        groups[(r["split"], r["seq"])].append(r)
    out = []
    for (split, seq), rs in sorted(groups.items(), key=lambda kv: (str(kv[0][0]), -1 if kv[0][1] is None
                                                                   else kv[0][1])):
        ok = [r for r in rs if r["status"] == "ok"]
        ts = sorted(r["t"] for r in rs if r["t"] is not None)
        mean = {}
        for c in ("d1", "d2", "flow"):
            vals = [r[f"valid_{c}"] for r in ok if r[f"valid_{c}"] is not None]
            mean[c] = sum(vals) / len(vals) if vals else None
        out.append({"split": split, "seq": seq, "samples": len(rs), "ok": len(ok), "failed": len(rs) - len(ok),
                    "frames": f"{ts[0]}–{ts[-1]}" if ts else "–", **{f"valid_{c}": v for c, v in mean.items()}})
    return out


def _quality(page: Page, path: Path, rows: list[dict]) -> None:
    from distill.generate.quality import quality
    from distill.teachers.registry import labels_from_files

    try:
        q = quality(path)
    except (DataError, OSError) as e:  # e.g. the tree the labels came from is gone: no GT to score against
        page.p(f"Not scored: {e}")
        return
    sources = sorted({r["source"] for r in rows})
    if not q["results"] and sources and all(labels_from_files(s) for s in sources):
        page.p(f"Nothing scored: the label set holds GT only (source {', '.join(sources)}); quality scores teacher "
               "labels against GT. The sample panels below draw it against the tree's GT files.")
        return
    if not q["results"]:
        page.p(f"Nothing scored: no teacher-labelled sample of {path} has GT (GT comes from discovery: KITTI's 10→11 "
               f"pairs of the training split and every pair of a synthetic tree; GT rows are not scored against "
               f"themselves). {q['skipped_without_gt']} rows without GT.")
        return
    page.facts([("scored samples", ", ".join(f"{s}: {n}" for s, n in q["scored"].items())),
                ("skipped (no GT)", q["skipped_without_gt"])])
    order = list(METRIC_WORDS)
    results = sorted(q["results"], key=lambda r: (r["source"], order.index(r["metric"]) if r["metric"] in order
                                                  else len(order), r["metric"]))
    page.table(["source", "devkit metric", "quantity"] + [f"outliers, {w} (%)" for _, w in QUALITY_RATES]
               + ["density (%)"],
               [[r["source"], r["metric"], METRIC_WORDS.get(r["metric"], "")] + [100.0 * r[k] for k, _ in QUALITY_RATES]
                + [100.0 * r["density"]] for r in results])
    page.p("Pooled over the scored samples as the devkit pools a folder: outliers > 3 px and > 5 %; 'all GT px' "
           "counts pixels without a label as the devkit fills them, 'estimated px' scores the labelled pixels only; "
           "density: the share of GT pixels the labels cover (distill manifest quality).", note=True)


def _discovered_gt(sample, row: dict):
    """``sample`` (distill.viz.sample) with the GT that discovery finds for ``row`` (a synthetic tree's multiview
    pairs) where ``sample_from_labels`` found none."""
    if any(q.gt is not None for q in sample.quantities) or not row.get("kitti_root"):
        return sample
    from distill.kitti import list_samples
    from distill.labels.gt import NOC_FOLDERS, OCC_FOLDERS
    from distill.labels.kitti_png import read_disp_png, read_flow_png
    from distill.viz.sample import QUANTITIES, pair_metrics

    try:
        found = {s.sample_id: s for s in list_samples(row["kitti_root"], row["split"], usable_only=False)}
    except (DataError, OSError):
        return sample
    gt = found[row["sample_id"]].gt if row["sample_id"] in found else {}
    if not gt:
        return sample
    quantities = []
    for (_, comp, _, _), q in zip(QUANTITIES, sample.quantities, strict=True):
        read = read_flow_png if comp == "flow" else read_disp_png
        if OCC_FOLDERS[comp] in gt:
            values, occ = read(gt[OCC_FOLDERS[comp]])
            noc = read(gt[NOC_FOLDERS[comp]])[1] if NOC_FOLDERS[comp] in gt else None
            if q.est is None or q.est.shape[:2] == values.shape[:2]:
                q = dataclasses.replace(q, gt=values, gt_valid=occ, noc_valid=noc)
        quantities.append(q)
    quantities = tuple(quantities)
    return dataclasses.replace(sample, quantities=quantities, metrics=pair_metrics(quantities),
                               title=f"{sample.title} vs the tree's GT")


def pick_samples(rows: list[dict], n: int) -> list[dict]:
    """Up to ``n`` ok rows, one per sequence first (sequences in order), the frame nearest the KITTI pair 10 first."""
    ok = sorted((r for r in rows if r["status"] == "ok"),
                key=lambda r: (abs((r["t"] if r["t"] is not None else 10) - 10), str(r["split"]), r["seq"] or 0,
                               r["sample_id"]))
    picked, seen = [], set()
    for r in ok:
        if len(picked) < n and (r["split"], r["seq"]) not in seen:
            picked.append(r)
            seen.add((r["split"], r["seq"]))
    for r in ok:
        if len(picked) < n and r not in picked:
            picked.append(r)
    return picked


def _panels(page: Page, path: Path, rows: list[dict], n: int) -> None:
    from distill.viz.figure import save_png
    from distill.viz.sample import sample_from_labels
    from distill.viz.sample_figure import metrics_line, sample_figure

    picked = pick_samples(rows, n)
    if not picked:
        page.p("No ok sample to draw." if n else "No panels asked for.")
        return
    for i, r in enumerate(picked):
        try:
            sample = _discovered_gt(sample_from_labels(path, r["sample_id"]), r)
        except (DataError, OSError, KeyError) as e:
            page.p(f"{r['sample_id']}: not drawn ({e})")
            continue
        drawn = sample_figure(sample)
        name = f"sample_{i + 1}.png"
        save_png(drawn.fig, page.out / name, description=drawn.title)
        page.image(name, f"{r['sample_id']} ({r['source']}): {metrics_line(sample.metrics)}",
                   alt=f"GT, label and error of {r['sample_id']}")


def _problems(page: Page, rows: list[dict]) -> None:
    failed = [r for r in rows if r["status"] != "ok"]
    again = [r for r in rows if r["status"] == "ok" and (r.get("attempt") or 1) > 1]
    if not failed and not again:
        page.p("Every sample is ok at its first attempt: none failed, none was labelled again.")
        return
    page.table(["sample", "source", "status", "attempt", "reason"],
               [[r["sample_id"], r["source"], r["status"], r.get("attempt"),
                 r.get("error") or ("labelled again after a failed attempt" if r["status"] == "ok" else "–")]
                for r in failed + again])
    page.p("failed: kept in the manifest with the error, labelled again by the next distill generate of the same "
           "config; ok at attempt > 1: labelled again after a failure (e.g. a shard that distill manifest repair "
           "marked damaged).", note=True)


def labels_page(path: Path, out: Path, panels: int = PANELS) -> Page:
    """The page of the label set ``path``; its sample panels go to ``out``."""
    from distill.generate.inspect import stats
    from distill.labels.store import LabelStore

    st = stats(path)
    rows = LabelStore(path).table(status=None).to_pylist()
    page = Page(out, f"Label set: {path.name}", f"{path} · {st['samples']} samples · teacher "
                f"{_distinct(rows, 'teacher')}")
    page.section("manifest")
    _facts(page, path, rows, st)
    page.section("coverage per sequence")
    cov = coverage(rows)
    page.table(["split", "sequence", "samples", "ok", "failed", "frames t", "valid D1 (%)", "valid D2 (%)",
                "valid flow (%)"],
               [[c["split"], c["seq"], c["samples"], c["ok"], c["failed"], c["frames"]]
                + [None if c[k] is None else 100.0 * c[k] for k in ("valid_d1", "valid_d2", "valid_flow")]
                for c in cov], decimals=1)
    page.section("quality against GT")
    _quality(page, path, rows)
    page.section("sample panels")
    _panels(page, path, rows, panels)
    page.section("failed and relabelled samples")
    _problems(page, rows)
    return page

