"""Learning curves: held-out validation at fixed step intervals, as JSONL, and the convergence rule.

Every validation of a run is one line of ``RUN/val.jsonl``::

    {"stage": 0, "stage_name": "px", "step": 250, "global_step": 250, "D1-all": 7.9, "Fl-all": 31.2, ...}

rates in percent (devkit outliers, distill.training.validate.evaluate_model). A resumed run re-validates the steps
after its last checkpoint, so :func:`read_curve` keeps the last record of each global step.

**Converged**: over the last ``tail`` (20 %) of the run's steps, held-out D1-all and Fl-all each improved by
less than ``tol`` (5 %) relative. The improvement is read from the least-squares line through the tail's
validations (the last one at or before the tail's start and every one after it):
``(fit(start) − fit(end)) / fit(start) < tol``. With two points that is (start − end) / start; with more, a
single lucky validation does not count as progress: held-out rates on a few dozen pairs move by more than
5 % relative between neighbouring validations (D1-all 2.5 ± 0.2 %), and the best of several such values
is below their mean by construction. A run with no validation before its tail cannot be judged (``None``).

A run of several stages (Px→Gt: proxies, then GT) is converged when every stage is, each over the last 20 %
of its own steps: the last 20 % of the whole run would be the GT stage itself, and its gain the effect of
the switch to GT, which more steps would not remove.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Sequence
from pathlib import Path

from distill.labels.errors import write_error

CURVE = "val.jsonl"
CONVERGENCE_METRICS = ("D1-all", "Fl-all")


def append_curve(path: Path, record: dict) -> None:
    """Append one validation record as a JSON line (flushed and fsynced: a killed run keeps what it measured).

    A write the OS refuses cuts the file back to its previous lines and raises a WriteError naming it."""
    import os

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = (json.dumps(record) + "\n").encode("utf-8")
    fd = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    size = os.fstat(fd).st_size
    try:
        while data:
            data = data[os.write(fd, data):]
        os.fsync(fd)
    except OSError as e:
        with contextlib.suppress(OSError):
            os.ftruncate(fd, size)
        refused = write_error(path, e)
        if refused is None:
            raise
        raise refused from e
    finally:
        os.close(fd)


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


def _trend(points: Sequence[tuple[float, float]]) -> tuple[float, float]:
    """The least-squares line through (step, value) points, evaluated at the first and the last step."""
    n = len(points)
    mx = sum(x for x, _ in points) / n
    my = sum(y for _, y in points) / n
    sxx = sum((x - mx) ** 2 for x, _ in points)
    slope = sum((x - mx) * (y - my) for x, y in points) / sxx if sxx > 0 else 0.0
    x0, x1 = points[0][0], points[-1][0]
    return my + slope * (x0 - mx), my + slope * (x1 - mx)


def convergence(records: Sequence[dict], stage_steps: int | Sequence[int], tail: float = 0.2, tol: float = 0.05,
                metrics: Sequence[str] = CONVERGENCE_METRICS) -> dict:
    """The rule of the module docstring for a run of ``stage_steps`` (one count, or one per stage).

    One stage: {"converged": bool | None, "tail_from": global step, "<metric>": rel. gain}. Several: the same
    keys for the last stage, "converged" over every stage (None when one cannot be judged), and "stages"
    with each stage's verdict. A stage's records are its validations and the one at its start (the previous
    stage's last, or step 0).
    """
    steps = [int(stage_steps)] if isinstance(stage_steps, int) else [int(n) for n in stage_steps]
    if len(steps) == 1:
        return _converged(records, steps[0], tail, tol, metrics)
    per, start = [], 0
    for n in steps:
        mine = [r for r in records if start <= r["global_step"] <= start + n]
        local = [{**r, "global_step": r["global_step"] - start} for r in mine]
        v = _converged(local, n, tail, tol, metrics)
        if v["tail_from"] is not None:
            v["tail_from"] += start
        per.append(v)
        start += n
    verdicts = [v["converged"] for v in per]
    overall = None if None in verdicts else all(verdicts)
    return {**per[-1], "converged": overall, "stages": per}


def _converged(records: Sequence[dict], total_steps: int, tail: float, tol: float, metrics: Sequence[str]) -> dict:
    """One stage's verdict (``records`` in its own steps, 0 = its start).

    The tail starts at the last validation at or before ``(1 − tail) · total_steps`` and takes every record
    after it. A relative gain is (fit(start) − fit(end)) / fit(start) of the least-squares line through the
    tail (0 when fit(start) ≤ 0); a run that got worse has a negative gain.
    """
    start_step = (1.0 - tail) * total_steps
    before = [r for r in records if r["global_step"] <= start_step]
    after = [r for r in records if r["global_step"] > start_step]
    out: dict = {"tail_from": None, "converged": None}
    if not before or not after:
        return out
    out["tail_from"] = before[-1]["global_step"]
    ok = True
    for m in metrics:
        pts = [(float(r["global_step"]), float(r[m])) for r in [before[-1], *after] if m in r]
        if m not in before[-1] or len(pts) < 2:
            return {**out, "converged": None}
        start, end = _trend(pts)
        gain = (start - end) / start if start > 0 else 0.0
        out[m] = round(gain, 4)
        ok = ok and gain < tol
    out["converged"] = ok
    return out


def convergence_windows(stage_steps: int | Sequence[int], tail: float = 0.2) -> list[tuple[float, float]]:
    """The global steps (first, last) of the last ``tail`` of each stage's steps: where :func:`convergence` judges
    a run of ``stage_steps`` (one count, or one per stage)."""
    steps = [int(stage_steps)] if isinstance(stage_steps, int) else [int(n) for n in stage_steps]
    out, start = [], 0
    for n in steps:
        out.append((start + (1.0 - tail) * n, float(start + n)))
        start += n
    return out
