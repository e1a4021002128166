"""Learning curves: held-out validation at fixed step intervals, as JSONL, and the convergence rule.

Every validation of a run is one line of ``RUN/val.jsonl``::

    {"stage": 0, "stage_name": "px", "step": 250, "global_step": 250, "D1-all": 7.9, "Fl-all": 31.2, ...}

rates in percent (devkit outliers, students.validate.evaluate_model). A resumed run re-validates the steps
after its last checkpoint, so :func:`read_curve` keeps the last record of each global step.

**Converged**: over the last ``tail`` (20 %) of the run's steps, held-out D1-all and Fl-all each improved by
less than ``tol`` (5 %) relative, i.e. ``(value at the start of the tail − best value in the tail) / value at
the start of the tail < tol``. A run with no validation before its tail cannot be judged (``None``).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

CURVE = "val.jsonl"
CONVERGENCE_METRICS = ("D1-all", "Fl-all")


def append_curve(path: Path, record: dict) -> None:
    """Append one validation record as a JSON line (flushed and fsynced: a killed run keeps what it measured)."""
    import os

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps(record) + "\n")
        f.flush()
        os.fsync(f.fileno())


def read_curve(path: Path) -> list[dict]:
    """The records of ``path`` in global-step order, the last one of each global step (a torn last line is skipped)."""
    path = Path(path)
    if not path.exists():
        return []
    by_step: dict[int, dict] = {}
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            rec = json.loads(line)
        except json.JSONDecodeError:
            continue  # a line cut by a kill mid-write
        by_step[int(rec["global_step"])] = rec
    return [by_step[k] for k in sorted(by_step)]


def convergence(records: Sequence[dict], total_steps: int, tail: float = 0.2, tol: float = 0.05,
                metrics: Sequence[str] = CONVERGENCE_METRICS) -> dict:
    """The rule of the module docstring: {"converged": bool | None, "tail_from": step, "<metric>": rel. gain}.

    The tail starts at the last validation at or before ``(1 − tail) · total_steps``; its end is every record
    after that. A relative gain is (start − best after it) / start (0 when start is 0).
    """
    start_step = (1.0 - tail) * total_steps
    before = [r for r in records if r["global_step"] <= start_step]
    after = [r for r in records if r["global_step"] > start_step]
    out: dict = {"tail_from": None, "converged": None}
    if not before or not after:
        return out
    base = before[-1]
    out["tail_from"] = base["global_step"]
    ok = True
    for m in metrics:
        if m not in base:
            return {**out, "converged": None}
        best = min(r[m] for r in after if m in r)
        gain = (base[m] - best) / base[m] if base[m] > 0 else 0.0
        out[m] = round(gain, 4)
        ok = ok and gain < tol
    out["converged"] = ok
    return out
