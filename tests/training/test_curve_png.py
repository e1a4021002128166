"""RUN/curves.png (distill.training.curve_png): drawn from RUN/val.jsonl with each stage's convergence window, and a
failure to draw is one log line that leaves the previous picture in place."""

from __future__ import annotations

import pytest

from distill.training.curve_png import CURVES_PNG, curve_windows, refresh_curves_png, write_curves_png
from distill.training.curves import CURVE, append_curve, convergence_windows


def _val(run, steps):
    for g in steps:
        append_curve(run / CURVE, {"stage": int(g > 8), "global_step": g, "D1-all": 2.0 - g / 20, "D2-all": 2.5,
                                   "Fl-all": 9.0 - g / 5, "SF-all": 10.0})


def test_convergence_windows_are_the_last_fifth_of_each_stage():
    assert convergence_windows(300) == [(240.0, 300.0)]
    assert convergence_windows([240, 60]) == [(192.0, 240.0), (288.0, 300.0)]
    assert curve_windows(["px", "gt"], [8, 2]) == [(6.4, 8.0, "last fifth of stage px"),
                                                   (9.6, 10.0, "last fifth of stage gt")]
    assert curve_windows(["gt"], [10]) == [(8.0, 10.0, "last fifth of the steps")]


def test_curves_png_draws_the_run_and_names_its_last_step(tmp_path, monkeypatch):
    from PIL import Image

    import distill.viz.curve_chart as chart

    drawn = []
    real = chart.curves_figure
    monkeypatch.setattr(chart, "curves_figure", lambda *a, **k: drawn.append((a, k)) or real(*a, **k))
    _val(tmp_path, (0, 4, 8, 10))
    write_curves_png(tmp_path, "px-then-gt", ["px", "gt"], [8, 2])
    with Image.open(tmp_path / CURVES_PNG) as im:
        assert im.text["Description"] == "validations 4, last global step 10"
    (series, metrics, title, windows), _ = drawn[0]
    assert [r["global_step"] for r in series[0]["runs"][0]] == [0, 4, 8, 10] and series[0]["label"] == "px-then-gt"
    assert "Fl-all" in metrics and title == "Held-out learning curves of a px-then-gt run: 4 validations over 10 steps"
    assert windows == curve_windows(["px", "gt"], [8, 2])


def test_a_failure_to_draw_is_one_log_line_and_keeps_the_last_picture(tmp_path, monkeypatch):
    import distill.viz.curve_chart as chart

    _val(tmp_path, (0, 4))
    assert refresh_curves_png(tmp_path, "gt", ["gt"], [10], print)
    before = (tmp_path / CURVES_PNG).read_bytes()

    def broken(*a, **k):
        raise RuntimeError("no font\nsecond line")

    monkeypatch.setattr(chart, "curves_figure", broken)
    lines = []
    _val(tmp_path, (8,))
    assert refresh_curves_png(tmp_path, "gt", ["gt"], [10], lines.append) is False
    assert lines == [f"{tmp_path / CURVES_PNG}: not redrawn (RuntimeError: no font second line)"]
    assert (tmp_path / CURVES_PNG).read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == [CURVES_PNG, CURVE]


@pytest.mark.parametrize("records", [0, 1])
def test_curves_png_of_a_run_with_few_validations(tmp_path, records):
    _val(tmp_path, (0,)[:records])
    assert refresh_curves_png(tmp_path, "gt", ["gt"], [10], pytest.fail)
