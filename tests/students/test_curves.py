"""students.curves: the JSONL learning curve and the convergence rule on hand-made curves."""

from __future__ import annotations

import json

from students.curves import append_curve, convergence, read_curve


def _rec(step, d1, fl):
    return {"stage": 0, "step": step, "global_step": step, "D1-all": d1, "Fl-all": fl}


def test_read_keeps_the_last_record_of_each_step_and_skips_a_torn_line(tmp_path):
    path = tmp_path / "val.jsonl"
    for r in (_rec(0, 90, 80), _rec(10, 50, 60), _rec(10, 40, 55), _rec(20, 30, 40)):
        append_curve(path, r)
    with open(path, "a") as f:
        f.write('{"stage": 0, "glob')  # a kill mid-write
    got = read_curve(path)
    assert [r["global_step"] for r in got] == [0, 10, 20]
    assert got[1]["D1-all"] == 40  # the re-validation after a resume wins
    assert read_curve(tmp_path / "none.jsonl") == []
    assert json.loads(path.read_text().splitlines()[0]) == _rec(0, 90, 80)


def test_convergence_rule():
    flat = [_rec(0, 90, 80), _rec(50, 10, 30), _rec(80, 9.8, 29.5), _rec(90, 9.7, 29.0), _rec(100, 9.6, 28.9)]
    c = convergence(flat, 100)
    # tail starts at step 80 (the last validation at or before 80 % of 100); best after it: 9.6, 28.9
    assert c["tail_from"] == 80 and c["converged"] is True
    assert abs(c["D1-all"] - (9.8 - 9.6) / 9.8) < 1e-4 and abs(c["Fl-all"] - (29.5 - 28.9) / 29.5) < 1e-4
    falling = flat[:3] + [_rec(90, 9.0, 29.0), _rec(100, 8.0, 28.9)]  # D1 still gains 18 % in the tail
    assert convergence(falling, 100)["converged"] is False
    fl_falling = flat[:3] + [_rec(100, 9.7, 26.0)]  # Fl gains 12 %: one metric is enough to say "not yet"
    assert convergence(fl_falling, 100)["converged"] is False
    assert convergence(flat[:2], 100)["converged"] is None  # nothing after the tail's start
    assert convergence([], 100)["converged"] is None
    worse = flat[:3] + [_rec(100, 12.0, 35.0)]  # getting worse is no improvement: converged (gain < 0)
    assert convergence(worse, 100)["converged"] is True
