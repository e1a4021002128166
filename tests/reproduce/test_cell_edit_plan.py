"""run_cell's edit_plan: an experiment's change of a cell's plan runs, and the cell's key stays the one without it."""

from __future__ import annotations

from dataclasses import replace

import pytest

from distill.reproduce.cells import ROWS, CellContext, cell_key, run_cell
from distill.reproduce.presets import get_preset


class _Ran(Exception):
    """Raised by the stand-in for distill.training.run.run, with the plan it was given."""

    def __init__(self, plan):
        self.plan = plan


def test_edit_plan_changes_the_plan_that_runs_and_not_the_key(tmp_path, monkeypatch):
    import distill.training.plan as plan_mod
    import distill.training.run as run_mod
    from distill.training.data import StoreItem
    from distill.training.stages import ScheduleConfig, build_schedule

    init = tmp_path / "init.pt"
    init.write_bytes(b"weights")
    knobs = get_preset("cpu").train
    ctx = CellContext(tmp_path, tmp_path, tmp_path, tmp_path, init, "tiny", "ablation", knobs, (0, 1), (2,),
                      "cpu", 0, "labels")
    row = next(r for r in ROWS if r.key == "gt")
    made = []

    def make_plan(req):  # no tree, no labels: the plan of the request, over one made-up row
        stages = build_schedule(req.schedule, req.preset, req.train)
        made.append(plan_mod.Plan(req, stages, ((StoreItem("gt", "kitti15/training/000000_10"),),), (0, 1), (2,),
                                  "as asked"))
        return made[-1]

    def run(plan, log=None):
        raise _Ran(plan)

    monkeypatch.setattr(plan_mod, "make_plan", make_plan)
    monkeypatch.setattr(run_mod, "run", run)
    with pytest.raises(_Ran) as ran:
        run_cell(ctx, row, 0, lambda s: None, cell=tmp_path / "edited",
                 edit_plan=lambda p: replace(plan_mod.without_halvings(p), val_note="edited"))
    assert ran.value.plan.val_note == "edited" and ran.value.plan.stages[0].lr.boundaries == ()
    assert ran.value.plan.request == made[-1].request  # the run's config is the request's
    with pytest.raises(_Ran) as plain:
        run_cell(ctx, row, 0, lambda s: None, cell=tmp_path / "plain")
    assert plain.value.plan is made[-1] and plain.value.plan.stages[0].lr.boundaries != ()
    # the same request (and so key and config) but for the cell's folder: the edit is the plan's alone
    assert replace(ran.value.plan.request, out=None) == replace(plain.value.plan.request, out=None)
    assert ScheduleConfig(**cell_key(ctx, row, 0)["train"]) == ran.value.plan.request.train
