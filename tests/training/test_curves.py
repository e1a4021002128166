"""distill.training.curves: the JSONL learning curve and the convergence rule on hand-made curves."""

from __future__ import annotations

import json

from distill.training.curves import append_curve, convergence, read_curve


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
    # tail starts at step 80 (the last validation at or before 80 % of 100); D1 falls on a straight line
    assert c["tail_from"] == 80 and c["converged"] is True
    assert abs(c["D1-all"] - (9.8 - 9.6) / 9.8) < 1e-4  # recorded to 4 decimals
    # Fl: least squares through (80, 29.5), (90, 29.0), (100, 28.9): slope -0.03/step, fit 29.4333 -> 28.8333
    assert abs(c["Fl-all"] - 0.6 / 29.4333) < 1e-4
    falling = flat[:3] + [_rec(90, 9.0, 29.0), _rec(100, 8.0, 28.9)]  # D1 still gains 18 % in the tail
    assert convergence(falling, 100)["converged"] is False
    fl_falling = flat[:3] + [_rec(100, 9.7, 26.0)]  # Fl gains 12 %: one metric is enough to say "not yet"
    assert convergence(fl_falling, 100)["converged"] is False
    assert convergence(flat[:2], 100)["converged"] is None  # nothing after the tail's start
    assert convergence([], 100)["converged"] is None
    two = flat[:3] + [_rec(100, 9.0, 29.4)]  # two points: the fit is the points, (start - end) / start
    assert convergence(two, 100)["D1-all"] == round((9.8 - 9.0) / 9.8, 4)
    worse = flat[:3] + [_rec(100, 12.0, 35.0)]  # getting worse is no improvement: converged (gain < 0)
    assert convergence(worse, 100)["converged"] is True


def test_one_lucky_validation_is_not_progress():
    # held-out rates scatter between validations; the tail's trend, not its best value, is the improvement
    noisy = [_rec(0, 20, 40), _rec(80, 10.0, 30.0), _rec(90, 9.0, 30.3), _rec(100, 10.1, 29.9)]
    c = convergence(noisy, 100)
    assert c["converged"] is True and c["D1-all"] < 0  # best-of-tail would have read a 10 % gain
    steady = [_rec(0, 20, 40), _rec(80, 10.0, 30.0), _rec(90, 9.4, 30.0), _rec(100, 8.9, 30.0)]
    c = convergence(steady, 100)
    assert c["converged"] is False and abs(c["D1-all"] - 1.1 / 9.9833) < 1e-4  # fit 9.9833 -> 8.8833


def test_a_two_stage_run_is_judged_stage_by_stage():
    # Px for 80 steps, then GT for 20: the switch to GT drops D1 by 30 % (that is the schedule, not a
    # run that is still learning); each stage is flat over its own last 20 %
    curve = [_rec(0, 20, 40), _rec(40, 12, 31), _rec(60, 11.9, 30.8), _rec(70, 11.8, 30.7), _rec(80, 11.8, 30.6),
             _rec(85, 8.4, 30.0), _rec(90, 8.3, 30.0), _rec(95, 8.3, 29.9), _rec(100, 8.3, 29.9)]
    assert convergence(curve, 100)["converged"] is False  # as one stage: the tail is the GT stage
    c = convergence(curve, [80, 20])
    assert c["converged"] is True and [s["tail_from"] for s in c["stages"]] == [60, 95]
    assert c["tail_from"] == 95 and c["D1-all"] == 0.0
    px_falling = curve[:3] + [_rec(70, 11.0, 30.7), _rec(80, 10.0, 30.6)] + curve[5:]
    c = convergence(px_falling, [80, 20])
    assert c["converged"] is False and [s["converged"] for s in c["stages"]] == [False, True]
    assert convergence(curve[:5], [80, 20])["converged"] is None  # the GT stage has no validation yet
