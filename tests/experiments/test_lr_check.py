"""experiments/lr_check/lr_check.py's probes: their masks are the synthetic GT's own, their label changes what they
say; the library hooks they run through (distill.training.plan) change the cell's plan as the probes say."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from distill.kitti import list_samples
from distill.labels.kitti_png import read_disp_png, read_flow_png
from distill.synth import SynthConfig, generate_tree
from distill.training.data import StoreItem, gt_labels
from experiments.lr_check.lr_check import in_region, lidar_region, pair_items, within

# a LiDAR of 30 m reach, so that the depth cut removes pixels below the top rows too
CFG = SynthConfig(sequences=1, width=192, height=64, seed=11, frames=12, lidar_range=30.0)


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    return generate_tree(tmp_path_factory.mktemp("synth"), CFG)


def test_region_of_the_dense_gt_is_the_sparse_gt(tree):
    """dense-gt,region,pair10 trains on the GT row's labels: the region cut from pair 10→11's dense GT is
    data_scene_flow/training's sparse GT, pixel for pixel and value for value."""
    dense = gt_labels(next(s for s in list_samples(tree, "multiview", usable_only=False)
                             if s.sample_id.endswith("000000_10")).gt)
    sparse = list_samples(tree, "training", usable_only=False)[0].gt
    region = lidar_region(dense.d1, CFG)
    top = int(round(CFG.lidar_top * CFG.height))
    assert not region[:top].any() and 0.2 < region[top:].mean() < 0.95  # the top rows and far pixels are cut
    cut = in_region(dense, CFG)
    for c, name, read in (("d1", "disp_occ_0", read_disp_png), ("d2", "disp_occ_1", read_disp_png),
                          ("flow", "flow_occ", read_flow_png)):
        value, valid = read(sparse[name])
        np.testing.assert_array_equal(cut.valid[c], valid)
        np.testing.assert_array_equal(cut.get(c)[valid], value[valid])


def test_within_drops_only_what_is_off_by_more_than_3px(tree):
    """clean keeps a proxy pixel only where it is within 3 px of the dense GT (the flow by its end-point error)."""
    gt = gt_labels(list_samples(tree, "multiview", usable_only=False)[3].gt)
    labels = dataclasses.replace(gt, d1=gt.d1.copy(), flow=gt.flow.copy())
    labels.d1[:8] += 3.5  # the top 8 rows 3.5 px off: outliers
    labels.d1[8:16] += 2.5  # the next 8 within 3 px: kept
    labels.flow[:, :10] += np.float32([3.0, 3.0])  # end-point error 4.24 px in the first 10 columns
    kept = within(labels, gt)
    assert not kept.valid["d1"][:8].any()
    np.testing.assert_array_equal(kept.valid["d1"][8:], gt.valid["d1"][8:])
    assert not kept.valid["flow"][:, :10].any()
    np.testing.assert_array_equal(kept.valid["flow"][:, 10:], gt.valid["flow"][:, 10:])
    np.testing.assert_array_equal(kept.valid["d2"], gt.valid["d2"])


def test_pair_items_keeps_every_gt_row_and_the_proxies_of_pair_10():
    items = [StoreItem("proxy", "kitti15/multiview/000001_09"), StoreItem("proxy", "kitti15/multiview/000001_10"),
             StoreItem("gt", "kitti15/training/000001_10"), StoreItem("proxy", "kitti15/multiview/000002_10")]
    t_of = {"kitti15/multiview/000001_09": 9, "kitti15/multiview/000001_10": 10, "kitti15/multiview/000002_10": 10}
    assert pair_items(items, t_of) == tuple(items[1:])
    assert pair_items(items, t_of, pair=9) == (items[0], items[2])


def _cell(out, row, folder, lr, seed=0, converged=True, base="lr_check", key=None, scores=None, curve=()):
    import json

    d = out / base / row / folder
    d.mkdir(parents=True)
    (d / "cell.json").write_text(json.dumps({
        "row": row, "seed": seed, "key": key or {"train": {"lr0": lr}}, "scores": scores or {"F1-All": 9.0},
        "convergence": {"converged": converged, "D1-all": 0.01, "Fl-all": 0.02}, "seconds": {},
        "curve": list(curve)}))


def test_checked_cells_read_their_settings_back_from_the_folder_and_the_rule_picks_the_rate(tmp_path):
    from experiments.lr_check.lr_check import checked_cells
    from experiments.lr_check.rate_check import choose

    p = "cpu-translations-student"  # 900 steps, GT share 0.2
    _cell(tmp_path, "gt", f"{p}_lr0.0003_steps1200_ema0.99w_stage2continue_stageval", 3e-4, converged=False)
    _cell(tmp_path, "px-then-gt", f"{p}_lr0.0001_steps900_gt0.4_ema0.99w_stage2continue_stageval", 1e-4)
    _cell(tmp_path, "px", f"{p}_lr0.0001_steps900_ema0.99w_stage2continue_stageval_probe-region+pair10_seed1", 1e-4,
          seed=1)
    cells = {c["row"]: c for c in checked_cells(tmp_path, p, Path("KITTI"))}
    assert (cells["gt"]["steps"], cells["gt"]["gt_fraction"], cells["gt"]["probe"]) == (1200, 0.2, None)
    assert cells["gt"]["command"].endswith("--row gt --lr 0.0003 --steps 1200 --threads 1")
    assert (cells["px-then-gt"]["steps"], cells["px-then-gt"]["gt_fraction"]) == (900, 0.4)
    assert "--gt-fraction 0.4 --threads 1" in cells["px-then-gt"]["command"]
    assert cells["px"]["probe"] == "region+pair10" and cells["px"]["seed"] == 1
    assert cells["px"]["command"].endswith("--probe region,pair10 --seed 1 --threads 1")
    rows = ["gt", "px"]
    official, early = None, (0.4, 0.6)
    assert choose({(900, 1e-4, official): {"gt": True, "px": True},
                   (900, 3e-4, official): {"gt": False, "px": True}}, rows) == (900, 1e-4, official)
    assert choose({(900, 1e-4, official): {"gt": True, "px": True}, (900, 2e-4, official): {"gt": True, "px": True},
                   (1200, 3e-4, official): {"gt": True, "px": True}}, rows) == (900, 2e-4, official)  # shortest first
    longer = {(900, 3e-4, official): {"gt": False, "px": True}, (1200, 3e-4, official): {"gt": True, "px": True}}
    assert choose(longer, rows) == (1200, 3e-4, official)
    assert choose({(900, 1e-4, official): {"gt": False, "px": True}, (900, 3e-4, official): {"px": True}},
                  rows) is None  # none has all
    both = {(900, 3e-4, early): {"gt": True, "px": True}, (900, 3e-4, official): {"gt": True, "px": True},
            (900, 2e-4, (0.3, 0.5)): {"gt": True, "px": True}}
    assert choose(both, rows) == (900, 3e-4, official)  # the rate first, then the official halvings
    assert choose({**both, (900, 3e-4, official): {"gt": True}}, rows) == (900, 3e-4, early)


def test_halvings_go_in_the_folder_and_come_back_out_of_it(tmp_path):
    from experiments.lr_check.lr_check import checked_cells

    p = "cpu-translations-student"
    _cell(tmp_path, "px-then-gt", f"{p}_lr0.0003_steps1500_gt0.4_halv0.35-0.55_ema0.99w_stage2continue_stageval",
          3e-4)
    _cell(tmp_path, "gt", f"{p}_lr0.0003_steps1500_ema0.99w_stage2continue_stageval", 3e-4)
    cells = {c["row"]: c for c in checked_cells(tmp_path, p, Path("KITTI"))}
    assert (cells["px-then-gt"]["gt_fraction"], cells["px-then-gt"]["halvings"]) == (0.4, (0.35, 0.55))
    assert cells["px-then-gt"]["command"].endswith(
        "--steps 1500 --gt-fraction 0.4 --halvings 0.35,0.55 --threads 1")
    assert cells["gt"]["halvings"] is None and "--halvings" not in cells["gt"]["command"]


def test_cells_of_an_earlier_output_count_unless_out_holds_the_same_folder(tmp_path):
    import json

    from experiments.lr_check.lr_check import checked_cells
    from experiments.lr_check.rate_check import with_earlier

    p = "cpu-translations-student"
    _cell(tmp_path, "gt", f"{p}_lr0.0003_steps1500_halv0.4-0.6_ema0.99w_stage2continue_stageval", 3e-4)
    fresh = checked_cells(tmp_path, p, Path("KITTI"))
    stale = {**fresh[0], "final_scores": {"F1-All": 99.0}, "halvings": [0.4, 0.6]}
    old = {"row": "gt", "folder": f"{p}_lr0.0001_steps900_ema0.99w_stage2continue_stageval", "seed": 0}
    replicate = {"row": "px", "folder": f"{p}_lr0.0001_steps900_ema0.99w_stage2continue_stageval_seed1", "seed": 1,
                 "halvings": [0.4, 0.6]}
    earlier = tmp_path / "rates.json"
    earlier.write_text(json.dumps({"cells": [stale, old], "replicates": [replicate], "other_cells": []}))
    merged = with_earlier(fresh, earlier)
    assert [(c["row"], c["folder"]) for c in merged] == [("gt", old["folder"]), ("gt", fresh[0]["folder"]),
                                                          ("px", replicate["folder"])]
    assert merged[1]["final_scores"] == {"F1-All": 9.0}  # OUT's cell, not the earlier file's
    assert merged[0]["halvings"] is None and merged[2]["halvings"] == (0.4, 0.6)  # hashable, as checked_cells'
    assert with_earlier(fresh, None) == fresh


def test_the_gt_stage_rate_comes_back_from_the_key_and_held_out_cells_are_their_own(tmp_path):
    from experiments.lr_check.lr_check import checked_cells

    p = "cpu-translations-student-1500"  # stage2_lr continue
    folder = f"{p}_lr0.0008_steps1500_ema0.99w_stage2own_stageval_seed2"
    _cell(tmp_path, "px-then-gt", folder, 8e-4, seed=2, base="lr_check_heldout",
          key={"train": {"lr0": 8e-4, "stage2_lr": "own"}})
    assert checked_cells(tmp_path, p, Path("KITTI")) == []  # validation cells only
    (cell,) = checked_cells(tmp_path, p, Path("KITTI"), base="lr_check_heldout")
    assert cell["stage2_lr"] == "own" and cell["seed"] == 2
    assert cell["command"].endswith("--lr 0.0008 --stage2-lr own --seed 2 --val 0 --threads 1")


def _point(stage, step, v):
    return {"stage": stage, "step": step, "D1-all": v, "D2-all": v, "Fl-all": v, "SF-all": v}


PROXY_STAGE = [_point(0, 0, 40.0), _point(0, 60, 9.0)]


def _key(same, row, seed, **train):
    return {**same, "row": row, "seed": seed, "train": {"lr0": 8e-4, **train}}


def _table(tmp_path, gt_f1, same):
    """A results.json of two Gt and two Px→Gt cells with the F1-All values ``gt_f1`` and 6.0, 7.0."""
    import json

    from distill.reproduce.table import aggregate

    cells = [{"row": "gt", "seed": s, "key": _key(same, "gt", s), "scores": {"F1-All": f1, "D1-All": 1.0},
              "curve": []} for s, f1 in enumerate(gt_f1)]
    cells += [{"row": "px-then-gt", "seed": s, "key": _key(same, "px-then-gt", s, stage2_lr="continue"),
               "scores": {"F1-All": f1, "D1-All": 1.0}, "curve": [*PROXY_STAGE, _point(1, 30, 5.0)]}
              for s, f1 in enumerate((6.0, 7.0))]
    path = tmp_path / "results.json"
    path.write_text(json.dumps({"preset": "cpu-translations-student-1500", "cells": cells, "rows": aggregate(cells)}))
    return path, cells


def test_heldout_check_compares_each_setting_with_the_table_and_refuses_another_experiment(tmp_path, capsys,
                                                                                          monkeypatch):
    import json
    import sys

    from experiments.heldout_check import heldout_check

    p = "cpu-translations-student-1500"
    same = {"variant": "tiny", "init_sha256": "a" * 64, "labels": "k", "train_sequences": [0, 1], "heldout": [2]}
    table, cells = _table(tmp_path, (5.0, 5.5), same)
    for seed, f1 in ((0, 4.0), (1, 4.5)):
        folder = f"{p}_lr0.0008_steps1500_ema0.99w_stage2own_stageval" + (f"_seed{seed}" if seed else "")
        curve = [*PROXY_STAGE[:1], _point(0, 60, 9.0 + 0.25 * seed), _point(1, 30, 4.0)]  # seed 1: not the same
        _cell(tmp_path, "px-then-gt", folder, 8e-4, seed=seed, base="lr_check_heldout", curve=curve,
              scores={"F1-All": f1, "D1-All": 1.25}, key=_key(same, "px-then-gt", seed, stage2_lr="own"))
    gt_folder = f"{p}_lr0.0008_steps1500_ema0.99w_stage2continue_stageval"
    _cell(tmp_path, "gt", gt_folder, 8e-4, base="lr_check_heldout", key=cells[0]["key"],
          scores={"F1-All": 5.0, "D1-All": 1.0})  # the table's own Gt cell, run again
    argv = ["heldout_check", "--out", str(tmp_path), "--preset", p, "--root", "KITTI", "--table", str(table)]
    monkeypatch.setattr(sys, "argv", argv)
    heldout_check.main()
    res = json.loads(capsys.readouterr().out)
    own = next(g for g in res["groups"] if g["row"] == "px-then-gt")
    assert own["seeds"] == [0, 1] and own["knobs"]["stage2_lr"] == "own"
    assert own["stats"]["F1-All"]["seeds"] == [4.0, 4.5] and own["converged"] == {"seed0": True, "seed1": True}
    vs_gt = own["against"]["Gt"]["F1-All"]
    assert vs_gt["delta"] == pytest.approx(-1.0) and vs_gt["p"] == pytest.approx(2 / 6)  # 2 of the 6 splits
    assert own["against"]["Px→Gt"]["D1-All"]["delta"] == pytest.approx(0.25)
    pairs = own["paired_with_its_row"]["F1-All"]  # 4.0 − 6.0 and 4.5 − 7.0: both seeds better
    assert pairs["diffs"] == pytest.approx([-2.0, -2.5]) and pairs["seeds"] == [0, 1]
    assert pairs["delta"] == pytest.approx(-2.25) and pairs["p"] == pytest.approx(2 / 4)
    rep = {(r["row"], r["seed"]): (r["what"], r["max_abs_diff"]) for r in res["reproduced"]}
    assert rep == {("gt", 0): ("scores", 0.0), ("px-then-gt", 0): ("proxy stage, 2 validations", 0.0),
                   ("px-then-gt", 1): ("proxy stage, 2 validations", 0.25)}
    _cell(tmp_path, "px", gt_folder, 8e-4, base="lr_check_heldout",
          key={**_key(same, "px", 0), "heldout": [1]})  # validated elsewhere: not the table's experiment
    with pytest.raises(SystemExit, match="px/.*: its heldout differs from the table's cells"):
        heldout_check.main()
    monkeypatch.setattr(sys, "argv", [*argv[:-1], str(tmp_path / "missing.json")])
    with pytest.raises(SystemExit, match="--table .*missing.json: not a reproduce table2 results.json"):
        heldout_check.main()


def test_a_negative_val_is_refused_before_anything_is_prepared(tmp_path, monkeypatch, capsys):
    import sys

    from experiments.lr_check import lr_check

    monkeypatch.setattr(sys, "argv", ["lr_check.py", "--out", str(tmp_path / "out"), "--lr", "1e-4", "--val", "-1"])
    with pytest.raises(SystemExit) as e:
        lr_check.main()
    assert e.value.code == 2
    assert "--val: a number of training sequences ≥ 0, got -1" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_rate_check_lists_cells_without_their_keys():
    from experiments.lr_check.rate_check import listed

    cells = [{"row": "gt", "seed": 0, "key": {"train_sequences": list(range(160))}, "final_scores": {"F1-All": 4.0}}]
    assert listed(cells) == [{"row": "gt", "seed": 0, "final_scores": {"F1-All": 4.0}}]
    assert "key" in cells[0]  # the cell itself is left as it was


def test_probes_change_the_cells_plan_through_the_library_hooks(tree, tmp_path):
    """Each --probe is a change of the plan (run_cell's edit_plan), applied in order, by the hooks of
    distill.training.plan: nothing of the library is patched."""
    import functools
    import pickle

    import pyarrow as pa

    from distill.training.plan import Plan, TrainRequest, without_halvings
    from distill.training.stages import ScheduleConfig, build_schedule
    from experiments.lr_check.lr_check import probe_edit

    sid = next(s.sample_id for s in list_samples(tree, "multiview", usable_only=False) if s.sample_id.endswith("_10"))
    other = sid[:-2] + "09"
    items = (StoreItem("proxy", other), StoreItem("proxy", sid), StoreItem("gt", "kitti15/training/000000_10"))

    class Proxies:
        def table(self):
            return pa.table({"sample_id": [other, sid], "t": [9, 10]})

    req = TrainRequest(schedule="px", out=tmp_path, preset="smoke", train=ScheduleConfig(steps=10, lr0=1e-3))
    plan = Plan(req, build_schedule("px", "smoke", req.train), (items,), (0,), (1,), "", stores={"proxy": Proxies()})
    assert probe_edit("const-lr", CFG, tree) is without_halvings
    assert probe_edit("pair10", CFG, tree)(plan).items == ((items[1], items[2]),)
    edits = [probe_edit(p, CFG, tree) for p in ("dense-gt", "region")]
    edited = functools.reduce(lambda p, edit: edit(p), edits, plan)
    change = pickle.loads(pickle.dumps(edited.label_transform))  # what a loader worker that does not fork receives
    dense = gt_labels(next(s for s in list_samples(tree, "multiview", usable_only=False) if s.sample_id == sid).gt)
    zero = dataclasses.replace(dense, d1=np.zeros_like(dense.d1))
    got, want = change(items[1], zero), in_region(dense, CFG)  # the dense GT, then cut to the GT's region
    for c in ("d1", "d2", "flow"):
        np.testing.assert_array_equal(got.valid[c], want.valid[c])
        np.testing.assert_array_equal(got.get(c), want.get(c))
    assert change(items[2], zero) is zero  # GT rows as they are
    assert edited.request == plan.request and edited.items == plan.items
