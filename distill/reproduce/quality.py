"""The sixth row: the proxies' own quality (`distill manifest quality`), raw and with the consistency masks."""

from __future__ import annotations

from pathlib import Path

from distill.reproduce.cells import COLUMNS
from distill.reproduce.teacher import MASK_PREFIX


def _row(label: str, results: list[dict], scored: int) -> dict:
    by = {r["metric"]: r for r in results}
    scores = {c: 100.0 * by[m]["all"] for c, m in COLUMNS.items() if m in by}
    scores_est = {c: 100.0 * by[m]["all_est"] for c, m in COLUMNS.items() if m in by}
    dens = [by[m]["density"] for m in ("disp_occ_0", "disp_occ_1", "flow_occ") if m in by]
    return {"label": label, "scores": scores, "scores_estimated_pixels": scores_est,
            "density": sum(dens) / len(dens) if dens else 0.0, "scored": scored, "results": results}


def masked_quality(labels: Path, split: str = "multiview") -> dict:
    """As distill.generate.quality.quality, with valid[c] ANDed with the ``consistent_<c>`` extras."""
    from distill.kitti import list_samples
    from manifests.kitti_png import read_disp_png, read_flow_png, read_obj_map
    from manifests.store import LabelStore
    from students.data import and_extras
    from students.metrics import evaluate_sample

    store = LabelStore(labels)
    rows = store.table(split=split).to_pylist()
    cache: dict = {}
    pooled: dict = {}
    scored = 0
    for r in rows:
        key = (r["kitti_root"], r["split"])
        if key not in cache:
            cache[key] = {s.sample_id: s for s in list_samples(r["kitti_root"], r["split"], usable_only=False)}
        sample = cache[key].get(r["sample_id"])
        files = {k: v for k, v in (sample.gt if sample else {}).items() if k != "obj_map"}
        if not files:
            continue
        gt = {k: (read_flow_png if k.startswith("flow") else read_disp_png)(p) for k, p in files.items()}
        obj = read_obj_map(sample.gt["obj_map"]) if "obj_map" in sample.gt else None
        lab = and_extras(store.read(r["sample_id"]), MASK_PREFIX, r["sample_id"])
        pred = {name: (lab.get(c), lab.valid[c]) for c, name in (("d1", "disp_0"), ("d2", "disp_1"),
                                                                  ("flow", "flow")) if getattr(lab, c) is not None}
        for metric, counts in evaluate_sample(gt, pred, obj).items():
            pooled[metric] = counts if metric not in pooled else pooled[metric] + counts
        scored += 1
    return {"scored": scored, "results": [{"metric": m, **c.rates()} for m, c in sorted(pooled.items())]}


def proxy_quality(labels: Path, masked: bool) -> list[dict]:
    """Rows for the table: the proxies as trained on (raw) and, if they carry them, with the consistency masks."""
    from distill.generate.quality import quality

    q = quality(labels, split="multiview")
    out = [_row("proxies (label quality)", q["results"], sum(q["scored"].values()))]
    if masked:
        m = masked_quality(labels)
        out.append(_row("proxies, masked (label quality)", m["results"], m["scored"]))
    return out
