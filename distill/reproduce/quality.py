"""The sixth row: the proxies' own quality (`distill manifest quality`), raw and with the consistency masks."""

from __future__ import annotations

import json
from pathlib import Path

from distill.labels.atomic import write_text_atomic
from distill.reproduce.cells import COLUMNS
from distill.reproduce.lock import cell_lock, run_when_free
from distill.teachers.opencv_raw import MASK_PREFIX

QUALITY = "quality.json"  # OUT/quality.json: the rows of proxy_quality for one label set (its run key)


def _row(label: str, results: list[dict], scored: int) -> dict:
    by = {r["metric"]: r for r in results}
    scores = {c: 100.0 * by[m]["all"] for c, m in COLUMNS.items() if m in by}
    scores_est = {c: 100.0 * by[m]["all_est"] for c, m in COLUMNS.items() if m in by}
    dens = [by[m]["density"] for m in ("disp_occ_0", "disp_occ_1", "flow_occ") if m in by]
    return {"label": label, "scores": scores, "scores_estimated_pixels": scores_est,
            "density": sum(dens) / len(dens) if dens else 0.0, "scored": scored, "results": results}


def masked_quality(labels: Path, split: str = "multiview") -> dict:
    """distill.generate.quality.quality with valid[c] ANDed with the ``consistent_<c>`` extras."""
    from distill.generate.quality import quality
    from distill.training.data import and_extras

    return quality(labels, split=split, transform=lambda sid, lab: and_extras(lab, MASK_PREFIX, sid))


def proxy_quality(labels: Path, masked: bool) -> list[dict]:
    """Rows for the table: the proxies as trained on (raw) and, if they carry them, with the consistency masks."""
    from distill.generate.quality import quality

    q = quality(labels, split="multiview")
    out = [_row("proxies (label quality)", q["results"], sum(q["scored"].values()))]
    if masked:
        m = masked_quality(labels)
        out.append(_row("proxies, masked (label quality)", m["results"], sum(m["scored"].values())))
    return out


def shared_proxy_quality(out: Path, labels: Path, masked: bool, key: str, log, poll_s: float = 30.0) -> list[dict]:
    """proxy_quality, computed once per label set (``key``: its run key) for every process on ``out``: the first
    to get here scores the proxies under a lock and writes OUT/quality.json; the others wait for it and read it."""
    path = out / QUALITY

    def stored() -> list[dict] | None:
        if not path.exists():
            return None
        try:
            rec = json.loads(path.read_text())
            return rec["rows"] if rec["key"] == key and rec["masked"] == masked else None
        except (json.JSONDecodeError, KeyError, TypeError) as e:  # damaged by hand: scored again, and said so
            log(f"{path}: unreadable ({type(e).__name__}), the proxies will be scored again")
            return None

    def task() -> list[dict] | None:
        if (rows := stored()) is not None:
            return rows
        with cell_lock(out / "quality") as mine:
            if not mine:
                return None
            if (rows := stored()) is None:  # another process may have finished it meanwhile
                log("scoring the proxies themselves (manifest quality)")
                rows = proxy_quality(labels, masked)
                write_text_atomic(path, json.dumps({"key": key, "masked": masked, "rows": rows}))
            return rows

    return run_when_free([task], log, poll_s, what="proxy scoring")[0]
