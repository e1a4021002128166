"""RUN/curves.png: the run's held-out learning curves (RUN/val.jsonl), redrawn after every validation.

Drawing is never in the way of training: a figure that cannot be drawn or written is one log line, and the
previous curves.png (written atomically) stays as it was.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from distill.training.curves import CURVE, convergence_windows, read_curve

CURVES_PNG = "curves.png"
METRICS = ("D1-all", "D2-all", "Fl-all", "SF-all")


def curve_windows(stage_names: Sequence[str], stage_steps: Sequence[int]) -> list[tuple[float, float, str]]:
    """The convergence windows of a run's stages (global steps), labelled with the stage's name."""
    many = len(stage_steps) > 1
    return [(a, b, f"last fifth of stage {name}" if many else "last fifth of the steps")
            for (a, b), name in zip(convergence_windows(list(stage_steps)), stage_names, strict=True)]


def write_curves_png(run: Path, label: str, stage_names: Sequence[str], stage_steps: Sequence[int]) -> Path:
    """Draw RUN/val.jsonl into RUN/curves.png (atomically); the PNG's description names the last global step."""
    from distill.viz.curve_chart import curves_figure
    from distill.viz.figure import save_png

    run = Path(run)
    records = read_curve(run / CURVE)
    total = sum(stage_steps)
    title = f"Held-out learning curves of a {label} run: {len(records)} validations over {total} steps"
    fig = curves_figure([{"label": label, "colour": 0, "runs": [records]}], METRICS, title,
                        curve_windows(stage_names, stage_steps))
    last = records[-1]["global_step"] if records else None
    return save_png(fig, run / CURVES_PNG, description=f"validations {len(records)}, last global step {last}")


def refresh_curves_png(run: Path, label: str, stage_names: Sequence[str], stage_steps: Sequence[int],
                       log: Callable[[str], None]) -> bool:
    """:func:`write_curves_png`, or one log line when it fails (training goes on); whether it was written."""
    try:
        write_curves_png(run, label, stage_names, stage_steps)
        return True
    except Exception as e:  # any failure to draw leaves training running
        log(f"{Path(run) / CURVES_PNG}: not redrawn ({type(e).__name__}: {' '.join(str(e).split())})")
        return False
