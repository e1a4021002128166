"""distill.reproduce.chart: round grid values, and a long title shrunk to fit the figure, not cut at its edge."""

from __future__ import annotations

import numpy as np

from distill.reproduce.chart import render, render_curves, ticks

ROWS = [{"label": "Gt", "stats": {c: {"mean": 5.0, "min": 4.0, "max": 6.0} for c in ("F1-All", "D1-All", "D2-All",
                                                                                       "SF-All")}, "paper": None}]
SERIES = [{"label": "Gt", "colour": 0, "points": [{"global_step": s, "D1-all": 2.0 - s / 100, "D2-all": 2.0,
                                                    "Fl-all": 9.0, "SF-all": 9.5} for s in (0, 50, 100)]}]


def _title_ink(img: np.ndarray) -> tuple[int, int]:
    """(leftmost, rightmost) column with dark pixels in the title band (the top 34 rows)."""
    cols = np.flatnonzero((img[:34] < 128).any(axis=(0, 2)))
    return int(cols[0]), int(cols[-1])


def test_long_titles_fit_and_short_ones_keep_their_size():
    long = "Table 2 reproduction, preset cpu: tiny student, 3 seed(s), 40 held-out pairs, teacher " * 2
    # a title whose width at the first shrunk scale is still too wide (the width is not proportional to the scale)
    curves = ("Table 2 reproduction, preset cpu: tiny student, 3 seed(s), 40 held-out pairs, teacher "
              "distill.reproduce.teacher:RawOpenCVTeacher: held-out learning curves")
    for img in (render(ROWS, long), render_curves(SERIES, long), render_curves(SERIES, curves)):
        left, right = _title_ink(img)
        assert right < img.shape[1] - 5  # nothing cut
        assert right - left > 0.8 * img.shape[1]  # and it still spans the figure
    assert not (render_curves(SERIES, "")[:34] < 128).any()  # no title: nothing drawn (and no division by zero)
    short_a, short_b = render_curves(SERIES, "held-out"), render_curves(SERIES, "held-out curves of every cell")
    a, b = _title_ink(short_a), _title_ink(short_b)
    assert a[0] == b[0] and 40 < a[1] - a[0] < b[1] - b[0] < 400  # the default scale: width grows with the text


def test_ticks_are_round_values_below_the_top():
    assert ticks(12.6).tolist() == [0, 2, 4, 6, 8, 10, 12]  # a grid line at 7.56 labelled "8" misleads
    assert ticks(1.4).tolist() == [0, 0.2, 0.4, 0.6, 0.8, 1.0, 1.2]
    assert ticks(5.5).tolist() == [0, 1, 2, 3, 4, 5]
    assert ticks(80.0).tolist() == [0, 10, 20, 30, 40, 50, 60, 70]
