"""distill.viz's charts: the values drawn are the values given (bar heights, error bars, lines, bands), log axes
where the chart says so, a legend naming every row, and no matplotlib at `import distill`."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from distill.viz.curve_chart import curves_figure, seed_stats
from distill.viz.figure import log_ticks, metric_title, save_png
from distill.viz.scarcity_chart import scarcity_figure
from distill.viz.table_chart import table_figure

COLS = ("F1-All", "D1-All")


def _stats(mean, lo, hi):
    return {"mean": mean, "min": lo, "max": hi, "seeds": [lo, mean, hi]}


ROWS = [{"label": "Gt", "colour": 0, "stats": {"F1-All": _stats(6.0, 5.5, 6.4), "D1-All": _stats(1.0, 0.9, 1.2)}},
        {"label": "Px→Gt", "colour": 3, "stats": {"F1-All": _stats(8.0, 7.0, 9.0), "D1-All": _stats(1.1, 1.0, 1.3)}}]
PAPER = {"Gt": {"F1-All": 18.53, "D1-All": 4.58}, "Px→Gt": {"F1-All": 16.75, "D1-All": 4.22}}


def _legend_texts(legend) -> list[str]:
    return [t.get_text() for t in legend.get_texts()]


def test_table_bars_are_the_means_with_min_max_error_bars_and_the_paper_apart():
    fig = table_figure(ROWS, COLS, "Table 2 reproduction", paper=PAPER)
    ours, paper = fig.axes
    heights = [[p.get_height() for p in c.patches] for c in ours.containers if hasattr(c, "patches")]
    assert heights == [[6.0, 1.0], [8.0, 1.1]]
    bars = [c for c in ours.containers if hasattr(c, "errorbar") and c.errorbar is not None]
    segs = bars[1].errorbar.lines[2][0].get_segments()  # Px→Gt's vertical error lines, one per column
    assert [tuple(np.round(s[:, 1], 6)) for s in segs] == [(7.0, 9.0), (1.0, 1.3)]
    assert _legend_texts(ours.get_legend()) == ["Gt", "Px→Gt"]
    assert "min–max" in ours.get_legend().get_title().get_text()
    assert "real KITTI" in paper.get_title() and "real KITTI" not in ours.get_title()
    assert [[p.get_height() for p in c.patches] for c in paper.containers] == [[18.53, 4.58], [16.75, 4.22]]
    assert ours.get_shared_y_axes().get_siblings(ours) == [ours]  # its own y axis: not comparable
    assert ours.get_ylabel() == "held-out outliers (%)" and [t.get_text() for t in ours.get_xticklabels()] == \
        list(COLS)
    assert len(table_figure(ROWS, COLS, "t").axes) == 1  # no paper: one panel


def _run(values, steps=(0, 10, 20)):
    return [{"global_step": s, "D1-all": v, "Fl-all": 10 * v} for s, v in zip(steps, values, strict=True)]


def test_curves_are_the_seeds_mean_with_a_min_max_band_on_log_axes():
    series = [{"label": "Gt", "colour": 0, "runs": [_run([2.0, 1.5, 1.0]), _run([4.0, 2.5, 2.0])]},
              {"label": "Px", "colour": 1, "runs": [_run([3.0, 3.0, 3.0], (0, 10, 30)), _run([1.0, 1.0, 1.0])]}]
    fig = curves_figure(series, ("D1-all", "Fl-all"), "Held-out learning curves", [(16.0, 20.0, "Gt")])
    d1, fl = fig.axes
    assert d1.get_yscale() == fl.get_yscale() == "log"
    gt, px = d1.get_lines()[:2]
    assert gt.get_xdata().tolist() == [0, 10, 20] and gt.get_ydata().tolist() == [3.0, 2.0, 1.5]
    assert px.get_xdata().tolist() == [0, 10] and px.get_ydata().tolist() == [2.0, 2.0]  # steps every seed has
    assert fl.get_lines()[0].get_ydata().tolist() == [30.0, 20.0, 15.0]
    band = d1.collections[0].get_paths()[0].vertices
    assert band[:, 1].min() == 1.0 and band[:, 1].max() == 4.0  # min–max over the seeds
    rows_legend, windows_legend = fig.legends
    assert _legend_texts(rows_legend) == ["Gt", "Px"]
    assert "min–max over seeds" in rows_legend.get_title().get_text()
    assert _legend_texts(windows_legend) == ["1: steps 16–20, Gt"]
    spans = [p for p in d1.patches if p.get_x() == 16.0]
    assert spans and spans[0].get_width() == 4.0  # the window, shaded
    assert all(t.get_text() for t in d1.get_yticklabels())  # ticks labelled on the log axis
    assert d1.get_title() == "disparity outliers, first frame (D1-all)" and "%" in d1.get_ylabel()
    assert d1.get_xlabel() == "training step"


def test_seed_stats_of_no_runs_is_empty():
    assert seed_stats([], "D1-all") == ([], [], [], [])
    assert seed_stats([[{"global_step": 0, "Fl-all": 1.0}]], "D1-all") == ([], [], [], [])


def test_scarcity_lines_are_the_means_against_gt_counts_on_a_log_x_axis():
    pts = [{"gt_count": n, "stats": {"F1-All": _stats(m, m - 1, m + 1), "D1-All": _stats(m / 10, m / 20, m / 5)}}
           for n, m in ((8, 9.0), (32, 7.0), (160, 6.0))]
    fig = scarcity_figure([{"label": "Gt", "colour": 0, "points": pts}], COLS, "GT scarcity")
    f1, d1 = fig.axes
    assert f1.get_xscale() == "log" and f1.get_xticks().tolist() == [8, 32, 160]
    assert f1.get_lines()[0].get_ydata().tolist() == [9.0, 7.0, 6.0]
    assert d1.get_lines()[0].get_ydata().tolist() == pytest.approx([0.9, 0.7, 0.6])
    band = f1.collections[0].get_paths()[0].vertices
    assert band[:, 1].min() == 5.0 and band[:, 1].max() == 10.0
    assert _legend_texts(f1.get_legend()) == ["Gt"] and "min–max" in f1.get_legend().get_title().get_text()
    assert "GT sequences" in f1.get_xlabel() and f1.get_ylabel() == "held-out F1-All (%)"


def test_log_ticks_are_round_and_inside_the_range():
    assert log_ticks(0.9, 1.6) == [1.0, 1.2, 1.5]
    assert log_ticks(1.1, 1.55) == [1.1, 1.2, 1.3, 1.4, 1.5] and log_ticks(6.0, 16.0) == [6, 8, 10, 12, 15]
    assert log_ticks(0.8, 50.0) == [1, 2, 5, 10, 20, 50] and log_ticks(1e-3, 1e6, most=5) == [1e-3, 0.1, 10, 1e3, 1e5]
    assert log_ticks(29.6, 31.2) == [29.6, 30.0, 30.4, 30.8, 31.2] and log_ticks(0.9, 1.0) == [0.9, 0.95, 1.0]
    assert log_ticks(1.001, 1.004) == [1.001, 1.004] and log_ticks(0.0, 1.0) == []
    assert metric_title("F1-All") == "optical-flow outliers (F1-All)" and metric_title("x") == "x"


def test_save_png_is_atomic_and_carries_its_description(tmp_path):
    from PIL import Image

    path = save_png(table_figure(ROWS, COLS, "t"), tmp_path / "sub" / "c.png", description="last global step 6")
    with Image.open(path) as im:
        assert im.format == "PNG" and im.size == (800, 480) and im.text["Description"] == "last global step 6"
    assert [p.name for p in path.parent.iterdir()] == ["c.png"]  # no temporary file left


def test_import_distill_and_help_load_no_matplotlib():
    code = ("import sys, distill, distill.cli.app, distill.reproduce, distill.training.run, distill.viz.figure, "
            "distill.viz.curve_chart; print('matplotlib' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
    code = ("import sys; from distill.cli import main; sys.argv = ['distill', '--help']\n"
            "try:\n    main()\nexcept SystemExit:\n    pass\nprint('matplotlib' in sys.modules, file=sys.stderr)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stderr.strip().splitlines()[-1] == "False"
