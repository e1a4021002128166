"""The charts of a Table 2 run (OUT/table2.png, OUT/curves.png) from its rows and cells, drawn by distill.viz.

Every row keeps one colour in every chart: its index in distill.reproduce.cells.ROWS.
"""

from __future__ import annotations

from pathlib import Path

from distill.reproduce.cells import ROWS
from distill.reproduce.table import COLS, PAPER_TABLE2

CURVE_METRICS = ("D1-all", "D2-all", "Fl-all", "SF-all")
PAPER_TITLE = "The paper (Aleotti et al., AAAI 2020)\non real KITTI 2015: not comparable with the left"
TEACHER_WORDS = {"opencv-raw": "OpenCV SGBM + DIS", "opencv": "OpenCV SGBM + DIS, checked",
                 "student": "a trained DWARF student", "gt": "KITTI GT"}


def row_colour(key: str) -> int:
    """The palette index of the row ``key`` (its place in ROWS)."""
    keys = [r.key for r in ROWS]
    return keys.index(key) if key in keys else len(keys)


def teacher_words(name: str) -> str:
    """A teacher's name for a title: its words for a registered one, else the class name of ``module:Class``."""
    from distill.teachers.registry import ALIASES

    name = ALIASES.get(name, name)
    return TEACHER_WORDS.get(name, name.rpartition(":")[2] or name)


def table_title(preset: str, variant: str, seeds: int, heldout: int, teacher: str) -> str:
    """The words heading a Table 2 run's table and charts."""
    return (f"Table 2 reproduction, preset {preset}: {variant} student, {seeds} seed(s), {heldout} held-out pairs, "
            f"teacher: {teacher_words(teacher)}")


def curves_title(preset: str, seeds: int, heldout: int) -> str:
    """The words heading a Table 2 run's learning curves."""
    return f"Held-out learning curves of Table 2's rows, preset {preset}: {seeds} seed(s), {heldout} held-out pairs"


def render(rows: list[dict], title: str):
    """The Table 2 bar chart of ``rows`` (table.aggregate's) as a matplotlib Figure: ours with min–max error bars
    over seeds, and the paper's Table 2 in its own panel."""
    from distill.viz.table_chart import table_figure

    ours = [{"label": r["label"], "colour": row_colour(r["row"]), "stats": r["stats"]} for r in rows]
    return table_figure(ours, COLS, title, paper=PAPER_TABLE2, paper_title=PAPER_TITLE)


def write_chart(path: Path, rows: list[dict], title: str) -> Path:
    """:func:`render` as a PNG at ``path`` (atomically), ``title`` also its description."""
    from distill.viz.figure import save_png

    return save_png(render(rows, title), path, description=title)


def curve_series(cells: list[dict]) -> list[dict]:
    """One series per row for distill.viz.curve_chart: the learning curves of its seeds (the cells' val.jsonl)."""
    out = []
    for row in ROWS:
        mine = sorted((c for c in cells if c["row"] == row.key and c.get("curve")), key=lambda c: c["seed"])
        if mine:
            out.append({"label": row.label, "colour": row_colour(row.key), "runs": [c["curve"] for c in mine]})
    return out


def curve_windows(cells: list[dict]) -> list[tuple[float, float, str]]:
    """The convergence windows (global steps) of the cells' stages, one per distinct window, labelled with the
    rows (and, for a row of several stages, the stage) it judges."""
    from distill.training.curves import convergence_windows

    found: dict[tuple[float, float], list[str]] = {}
    for row in ROWS:
        cell = next((c for c in cells if c["row"] == row.key and c.get("plan")), None)
        if cell is None:
            continue
        stages = cell["plan"]["stages"]
        for (a, b), st in zip(convergence_windows([s["steps"] for s in stages]), stages, strict=True):
            name = row.label if len(stages) == 1 else f"{row.label} ({st['name']} stage)"
            found.setdefault((a, b), []).append(name)
    return [(a, b, ", ".join(names)) for (a, b), names in sorted(found.items())]


def render_curves(cells: list[dict], title: str):
    """The held-out learning curves of ``cells`` as a matplotlib Figure: per row the seeds' mean and min–max band,
    log y, the convergence windows shaded."""
    from distill.viz.curve_chart import curves_figure

    return curves_figure(curve_series(cells), CURVE_METRICS, title, curve_windows(cells))


def write_curves(path: Path, cells: list[dict], title: str) -> Path:
    """:func:`render_curves` as a PNG at ``path`` (atomically), ``title`` also its description."""
    from distill.viz.figure import save_png

    return save_png(render_curves(cells, title), path, description=title)
