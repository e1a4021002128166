"""The charts of a Table 2 run drawn from a committed results folder: table2.png's bars are the rows' means and
the paper's Table 2 sits in its own panel titled real KITTI; curves.png's lines are the seeds' means on log axes
with every row in the legend and every stage's convergence window; scarcity.png's lines are the points' means;
the titles are in words; redraw writes the three PNGs."""

from __future__ import annotations

import json
import shutil
import statistics
from pathlib import Path

import pytest

from distill.reproduce.chart import curve_windows, render, render_curves, table_title
from distill.reproduce.redraw import redraw
from distill.reproduce.scarcity import render as render_scarcity
from distill.reproduce.table import COLS, PAPER_TABLE2

RESULTS = Path(__file__).resolve().parents[2] / "docs" / "results" / "table2_cpu"


@pytest.fixture(scope="module")
def results():
    return json.loads((RESULTS / "results.json").read_text())


def test_table_chart_bars_are_the_rows_means_and_the_paper_is_apart(results):
    rows = results["rows"]
    fig = render(rows, table_title("cpu", "tiny", 3, 40, results["teacher"]))
    ours, paper = fig.axes
    bars = [c for c in ours.containers if hasattr(c, "patches")]  # (the error bars are containers too)
    drawn = [[p.get_height() for p in c.patches] for c in bars]
    assert drawn == [[r["stats"][c]["mean"] for c in COLS] for r in rows]
    assert [t.get_text() for t in ours.get_legend().get_texts()] == [r["label"] for r in rows]
    assert "real KITTI" in paper.get_title() and "synthetic" in ours.get_title()
    assert [[p.get_height() for p in c.patches] for c in paper.containers] == \
        [[PAPER_TABLE2[k][c] for c in COLS] for k in PAPER_TABLE2]
    # a row keeps its colour in both panels
    assert bars[3].patches[0].get_facecolor() == paper.containers[3].patches[0].get_facecolor()


def test_titles_are_words_not_module_paths():
    assert table_title("cpu", "tiny", 3, 40, "distill.reproduce.teacher:RawOpenCVTeacher") == \
        "Table 2 reproduction, preset cpu: tiny student, 3 seed(s), 40 held-out pairs, teacher: OpenCV SGBM + DIS"
    student = table_title("p", "tiny", 1, 2, "distill.student_teacher:StudentTeacher")
    assert student.endswith("teacher: a trained DWARF student")
    assert table_title("p", "tiny", 1, 2, "my.module:MyTeacher").endswith("teacher: MyTeacher")


def test_curves_are_the_seeds_means_per_row_on_log_axes(results):
    cells = results["cells"]
    fig = render_curves(cells, "Held-out learning curves")
    axes = [ax for ax in fig.axes if ax.get_visible()]
    assert len(axes) == 4 and all(ax.get_yscale() == "log" for ax in axes)
    fl = axes[2]
    assert "Fl-all" in fl.get_title()
    labels = [r["label"] for r in results["rows"]]
    for line, label in zip(fl.get_lines(), labels, strict=False):
        mine = [c for c in cells if c["label"] == label]
        steps = sorted({r["global_step"] for r in mine[0]["curve"]})
        want = [statistics.fmean(next(r["Fl-all"] for r in c["curve"] if r["global_step"] == s) for c in mine)
                for s in steps]
        assert line.get_xdata().tolist() == steps and line.get_ydata().tolist() == pytest.approx(want, abs=1e-12)
    rows_legend, windows_legend = fig.legends
    assert [t.get_text() for t in rows_legend.get_texts()] == labels
    assert "3 seeds" in rows_legend.get_title().get_text()
    # one-stage rows judged over steps 240–300; Px→Gt over the last fifth of each of its stages (240 + 60 steps)
    assert [w[:2] for w in curve_windows(cells)] == [(192.0, 240.0), (240.0, 300.0), (288.0, 300.0)]
    assert [t.get_text() for t in windows_legend.get_texts()][1] == "2: steps 240–300, Gt, Px, Px+Gt"


def test_scarcity_lines_are_the_points_means():
    sweep = json.loads((RESULTS / "scarcity.json").read_text())
    fig = render_scarcity(sweep["points"], "GT scarcity")
    f1, d1 = fig.axes
    assert f1.get_xscale() == "log"
    for ax, metric in ((f1, "F1-All"), (d1, "D1-All")):
        for line, row in zip(ax.get_lines(), ("gt", "px-then-gt"), strict=True):
            pts = sorted((p for p in sweep["points"] if p["row"] == row), key=lambda p: p["gt_count"])
            assert line.get_xdata().tolist() == [p["gt_count"] for p in pts]
            assert line.get_ydata().tolist() == [p["stats"][metric]["mean"] for p in pts]
        assert [t.get_text() for t in ax.get_legend().get_texts()] == ["Gt", "Px→Gt"]


def test_redraw_writes_the_folders_charts(tmp_path):
    for name in ("results.json", "scarcity.json"):
        shutil.copy(RESULTS / name, tmp_path / name)
    from PIL import Image

    assert sorted(p.name for p in redraw(tmp_path)) == ["curves.png", "scarcity.png", "table2.png"]
    with Image.open(tmp_path / "table2.png") as im:
        assert im.text["Description"] == table_title("cpu", "tiny", 3, 40, "opencv-raw")
    redraw(tmp_path, preset="cpu-frame")  # a study run under the cpu preset's name, titled as its own
    for name, start in (("table2.png", "Table 2 reproduction, preset cpu-frame: tiny student, 3 seed(s)"),
                        ("curves.png", "Held-out learning curves of Table 2's rows, preset cpu-frame: 3 seed(s)"),
                        ("scarcity.png", "GT scarcity, preset cpu-frame: tiny student, 2 seed(s)")):
        with Image.open(tmp_path / name) as im:
            assert im.format == "PNG" and im.text["Description"].startswith(start), name
