"""``distill manifest quality``: score stored labels with the devkit metrics against GT wherever GT exists.

GT comes from discovery (``Sample.gt``): KITTI's 10→11 pairs of the training split, and every multiview
pair of a synthetic tree (its dense-GT side folder). Rows whose sample has no GT are skipped.
Rows read from files (source ``gt``, distill.teachers.registry.labels_from_files) are skipped too (GT scored against
itself says nothing).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from distill.labels.kitti_png import read_disp_png, read_flow_png, read_obj_map
from distill.labels.schema import Labels
from distill.labels.store import LabelStore
from distill.teachers.registry import labels_from_files

_READERS = {"flow_occ": read_flow_png, "flow_noc": read_flow_png}


def quality(labels: Path, split: str | None = None, source: str | None = None,
            transform: Callable[[str, Labels], Labels] | None = None) -> dict:
    """Pooled devkit rates per (source, metric) over every ok row with GT. Returns a JSON-able dict.

    ``transform(sample_id, labels)`` may change the labels before scoring (e.g. stricter validity masks).
    """
    from distill.kitti import list_samples
    from distill.metrics import evaluate_sample

    store = LabelStore(labels)
    rows = [r for r in store.table(split=split, source=source).to_pylist() if not labels_from_files(r["source"])]
    gts: dict[tuple[str, str], dict] = {}
    pooled: dict[tuple[str, str], object] = {}
    scored: dict[str, int] = {}
    for r in rows:
        key = (r["kitti_root"], r["split"])
        if key not in gts:
            gts[key] = {s.sample_id: s for s in list_samples(r["kitti_root"], r["split"], usable_only=False)}
        sample = gts[key].get(r["sample_id"])
        gt_files = {k: v for k, v in (sample.gt if sample else {}).items() if k != "obj_map"}
        if not gt_files:
            continue
        gt = {k: _READERS.get(k, read_disp_png)(p) for k, p in gt_files.items()}
        obj = read_obj_map(sample.gt["obj_map"]) if "obj_map" in sample.gt else None
        lab = store.read(r["sample_id"])
        if transform is not None:
            lab = transform(r["sample_id"], lab)
        pred = {}
        for comp, name in (("d1", "disp_0"), ("d2", "disp_1"), ("flow", "flow")):
            if getattr(lab, comp) is not None:
                pred[name] = (lab.get(comp), lab.valid[comp])
        for metric, counts in evaluate_sample(gt, pred, obj).items():
            k = (r["source"], metric)
            pooled[k] = counts if k not in pooled else pooled[k] + counts
        scored[r["source"]] = scored.get(r["source"], 0) + 1
    results = [{"source": s, "metric": m, **c.rates()} for (s, m), c in sorted(pooled.items())]
    return {"labels": str(labels), "scored": scored, "skipped_without_gt": len(rows) - sum(scored.values()),
            "results": results}
