"""`distill reproduce table2 --preset smoke` end to end on its own tiny synthetic tree, then resumed."""

from __future__ import annotations

import json
from math import comb
from pathlib import Path

import cv2
import numpy as np
import pytest

from distill.machine import train_precision
from distill.reproduce.cells import COLUMNS, ROWS, cell_precisions
from distill.reproduce.table import EXACT_SPLITS, PAPER_TABLE2, aggregate, compare, markdown, paired_p, permutation_p


@pytest.mark.slow  # ~2.5 CPU-min (10 min wall under the shared machine's load)
def test_smoke_table2_end_to_end_and_resume(cli, tmp_path):
    out = tmp_path / "t2"
    r = cli("reproduce", "table2", "--preset", "smoke", "--out", str(out))
    assert r.code == 0, r.stderr[-2000:]
    res = json.loads((out / "results.json").read_text())
    from distill.reproduce.presets import get_preset

    assert get_preset(str(out / "table2_recipe.toml")) == get_preset("smoke")  # the resolved recipe beside it
    assert [row["label"] for row in res["rows"]] == [row.label for row in ROWS]
    assert res["heldout"] == [3] and res["train_sequences"] == [0, 1, 2]
    assert res["paper"]["Px→Gt"]["SF-All"] == 19.00
    for row in res["rows"]:
        for col in COLUMNS:
            s = row["stats"][col]
            assert 0.0 <= s["mean"] <= 100.0 and len(s["seeds"]) == 1 and s["std"] == 0.0
    for cell in res["cells"]:
        assert not cell["skipped"] and cell["images"] == 1 and len(cell["checkpoint_sha256"]) == 64
        assert cell["seconds"]["train"] > 0
    masked = [c for c in res["cells"] if c["row"] == "px-then-gt-masked"][0]
    assert masked["plan"]["stages"][0]["samples"] == 33  # 3 sequences x 11 multiview pairs
    # provenance: proxies by the raw OpenCV teacher, GT import, the shared pre-trained init
    assert res["provenance"]["proxies"]["samples"] == 33 and res["provenance"]["gt"]["samples"] == 3
    assert res["provenance"]["init"]["trained_now"] is True
    # label quality: masking removes pixels (density drops) and is scored on the same 33 rows
    raw, msk = res["label_quality"]
    assert raw["scored"] == msk["scored"] == 33 and msk["density"] < raw["density"] <= 1.0
    assert "filtering" in res["conclusions"]
    px = next(row for row in res["rows"] if row["label"] == "Px")["stats"]
    ratio = res["conclusions"]["px_over_proxies"]
    for col in ("F1-All", "D1-All"):  # the Px student's held-out error over its proxies' own
        assert ratio[col] == round(px[col]["mean"] / raw["scores"][col], 3)
    assert res["conclusions"]["px_within_1_5x_of_proxies"] == all(v <= 1.5 for v in ratio.values())
    vs = res["conclusions"]["px_then_gt_vs_gt"]["F1-All"]  # one seed a row: no split is less extreme
    assert vs["p"] == 1.0 and vs["seed_counts"] == [1, 1]
    assert res["precisions"] == [train_precision("auto", "cpu")[0]] and res["notes"] == []
    # stdout: the table in the paper's layout with the paper's numbers beside ours
    assert "| Px→Gt |" in r.stdout and "| 16.75 |" in r.stdout and "| 19.0 |" in r.stdout
    md = (out / "table.md").read_text()
    assert md.count("\n| ") == len(ROWS) + 2 + 1  # header + 5 rows + 2 quality rows
    img = cv2.imread(str(out / "table2.png"))
    assert img is not None and img.shape[2] == 3 and (img < 255).any()
    # learning curves: every cell validated at its start, at a fixed interval and at its end (4-step cells:
    # val_every 1 step), recorded in the cell and judged by the convergence rule
    for cell in res["cells"]:
        steps = [p["global_step"] for p in cell["curve"]]
        assert steps == list(range(5)), (cell["row"], steps)
        assert {"D1-all", "Fl-all", "SF-all"} <= set(cell["curve"][-1])
        assert cell["curve"][-1]["D1-all"] == pytest.approx(cell["val_during_training"]["D1-all"], abs=1e-3)
        assert cell["convergence"]["tail_from"] == 3 and cell["convergence"]["converged"] in (True, False)
        assert res["converged"][f"{cell['row']}/seed0"] == cell["convergence"]["converged"]
    assert res["all_converged"] == all(res["converged"].values())
    curves = cv2.imread(str(out / "curves.png"))
    assert curves is not None and (curves < 255).any()
    assert all((out / "cells" / c["row"] / f"seed{c['seed']}" / "run" / "curves.png").is_file() for c in res["cells"])
    # second invocation: every cell is skipped, same numbers. One cell reads as trained in bf16 (as on a CPU with
    # AMX): the key leaves the precision out, so it is still skipped, and the table says its cells are mixed
    other = "bf16" if res["precisions"] == ["fp32"] else "fp32"
    done = out / "cells" / "gt" / "seed0" / "cell.json"
    rec = json.loads(done.read_text())
    done.write_text(json.dumps({**rec, "plan": {**rec["plan"], "precision": other}}))
    r2 = cli("reproduce", "table2", "--preset", "smoke", "--out", str(out), "--json")
    assert r2.code == 0, r2.stderr[-2000:]
    res2 = json.loads(r2.stdout)
    assert res2["cells_skipped"] == len(res2["cells"]) == len(ROWS)
    assert res2["precisions"] == sorted({other, *res["precisions"]})
    assert [n for n in res2["notes"] if "different precisions" in n] == [
        f"cells trained at different precisions ({', '.join(res2['precisions'])}), on different kinds of machine: "
        "each cell's plan says which"]
    assert [r["stats"] for r in res2["rows"]] == [r["stats"] for r in res["rows"]]
    _gt_scarcity_on_the_same_out(cli, out, res)


def _gt_scarcity_on_the_same_out(cli, out, table2):
    """The sweep reuses table2's tree, labels and initial student, and its cells where N is every training
    sequence; each cell's GT stage holds exactly N pairs."""
    r = cli("reproduce", "gt-scarcity", "--preset", "smoke", "--out", str(out), "--gt-counts", "1,2,3")
    assert r.code == 0, r.stderr[-2000:]
    sc = json.loads((out / "scarcity.json").read_text())
    assert sc["provenance"]["init"]["trained_now"] is False  # table2's initial student, reused
    assert sc["provenance"]["init"]["path"] == table2["provenance"]["init"]["path"]
    # the record of the run that trained it (its time and samples), not a bare "already there"
    def run_record(init):  # tree_info says whether this call synthesised the tree
        return {k: v for k, v in init.items() if k not in ("trained_now", "tree_info")}

    assert run_record(sc["provenance"]["init"]) == run_record(table2["provenance"]["init"])
    assert sc["provenance"]["init"]["seconds"] == table2["provenance"]["init"]["seconds"] > 0
    subsets = {int(n): s for n, s in sc["gt_subsets"].items()}
    assert set(subsets[1]) < set(subsets[2]) <= {0, 1, 2}  # nested subsets of the training sequences
    for cell in sc["cells"]:
        stages = cell["plan"]["stages"]
        assert stages[-1]["samples"] == stages[-1]["of_which_gt"] == cell["gt_count"]
        if cell["row"] == "px-then-gt":
            assert stages[0]["samples"] == 33 and stages[0]["of_which_gt"] == 0  # proxies of all 3 sequences
    assert [(p["label"], p["gt_count"]) for p in sc["points"]] == [
        ("Gt", 1), ("Gt", 2), ("Gt", 3), ("Px→Gt", 1), ("Px→Gt", 2), ("Px→Gt", 3)]
    # finished: a rerun trains nothing, and --json prints what scarcity.json holds
    again = cli("reproduce", "gt-scarcity", "--preset", "smoke", "--out", str(out), "--gt-counts", "1,2,3", "--json")
    assert again.code == 0, again.stderr[-2000:]
    printed = json.loads(again.stdout)
    assert printed["points"] == sc["points"]
    assert [(c["key"], c["scores"]) for c in printed["cells"]] == [(c["key"], c["scores"]) for c in sc["cells"]]
    table_cells = {(c["row"], c["seed"]): c for c in table2["cells"]}
    for cell in sc["cells"]:
        assert cell["skipped"] == (cell["gt_count"] == 3)
        if cell["gt_count"] == 3:
            assert cell["scores"] == table_cells[(cell["row"], cell["seed"])]["scores"]
    assert "| Px→Gt | 2 |" in r.stdout
    img = cv2.imread(str(out / "scarcity.png"))
    assert img is not None and (img < 255).any()


def test_gt_subsets_are_nested_seeded_and_checked():
    from distill.labels.errors import ConfigError
    from distill.reproduce.scarcity import gt_subsets

    train = tuple(range(160))
    a = gt_subsets(train, (8, 32, 160))
    assert [len(a[n]) for n in (8, 32, 160)] == [8, 32, 160]
    assert set(a[8]) < set(a[32]) < set(a[160]) == set(train)
    assert a[8] != tuple(range(8)) and a == gt_subsets(train, (8, 32, 160))  # shuffled, deterministic
    with pytest.raises(ConfigError, match="1..160"):
        gt_subsets(train, (0, 8))
    with pytest.raises(ConfigError, match="1..160"):
        gt_subsets(train, (161,))


def test_aggregate_mean_spread_and_markdown():
    cells = [{"row": "gt", "seed": s, "scores": {c: v + s for c, v in PAPER_TABLE2["Gt"].items()}} for s in (0, 1)]
    rows = aggregate(cells)
    st = rows[0]["stats"]["F1-All"]
    assert rows[0]["label"] == "Gt" and st["seeds"] == [18.53, 19.53]
    assert np.isclose(st["mean"], 19.03) and np.isclose(st["std"], np.sqrt(0.5))
    md = markdown(rows, [], "h")
    assert "| Gt | 19.03 ± 0.71 | 18.53 |" in md


def test_permutation_p_is_the_exact_share_of_splits():
    # 3 against 3 fully apart: only the observed split and its mirror are as extreme, 2 of C(6, 3) = 20
    assert permutation_p([1.0, 2.0, 3.0], [4.0, 5.0, 6.0]) == pytest.approx(0.1)
    assert permutation_p([4.0, 5.0, 6.0], [1.0, 2.0, 3.0]) == pytest.approx(0.1)  # two-sided
    # 6 against 6 fully apart: 2 of C(12, 6) = 924
    assert permutation_p([0.1 * i for i in range(6)], [5 + 0.1 * i for i in range(6)]) == pytest.approx(2 / 924)
    assert permutation_p([1.0, 1.0], [1.0, 1.0]) == 1.0  # equal groups: every split is as extreme
    # 2 against 2 with one overlap: splits {1,3}|{2,4} and {1,2}|{3,4} and their mirrors have |Δ| >= 1, of 6
    assert permutation_p([1.0, 3.0], [2.0, 4.0]) == pytest.approx(4 / 6)



def test_permutation_p_samples_splits_beyond_the_exact_limit():
    # 12 against 12: C(24, 12) = 2.7M splits, so EXACT_SPLITS seeded draws; fully apart, almost none is as extreme
    assert comb(24, 12) > EXACT_SPLITS
    apart = permutation_p([0.1 * i for i in range(12)], [5 + 0.1 * i for i in range(12)])
    assert apart < 5 / EXACT_SPLITS and apart == permutation_p([0.1 * i for i in range(12)],
                                                                [5 + 0.1 * i for i in range(12)])  # seeded
    assert permutation_p([1.0] * 12, [1.0] * 12) == 1.0
    # two groups drawn alike: the sampled p of an interleaved pair is large
    assert permutation_p([float(i) for i in range(0, 24, 2)], [float(i) for i in range(1, 24, 2)]) > 0.5


def test_paired_p_is_the_exact_share_of_sign_flips():
    # 6 pairs all one way: only the observed signs and their mirror are as extreme, 2 of 2^6 = 64
    assert paired_p([-0.8, -0.3, -0.5, -0.1, -0.2, -0.4]) == pytest.approx(2 / 64)
    assert paired_p([0.8, 0.3, 0.5, 0.1, 0.2, 0.4]) == pytest.approx(2 / 64)  # two-sided
    # 3 pairs: any flip brings |sum| from 2.5 down to 1.5 or 0.5, so only the 2 patterns of one sign are as extreme
    assert paired_p([1.0, 1.0, 0.5]) == pytest.approx(2 / 8)
    assert paired_p([1.0, -1.0]) == 1.0  # mean 0: every pattern is as extreme
    assert paired_p([]) == 1.0  # no pairs show nothing
    assert paired_p([2.0, 1.0]) == pytest.approx(2 / 4)  # |±2 ± 1|: 3, 3, 1, 1
    many = [0.1 * (i + 1) for i in range(20)]  # 2^20 patterns: seeded draws
    assert paired_p(many) < 5 / EXACT_SPLITS and paired_p(many) == paired_p(many)


def test_cell_precisions_are_the_distinct_precisions_of_the_plans():
    cells = [{"plan": {"precision": "fp32"}}, {"plan": {"precision": "bf16"}}, {"plan": {"precision": "fp32"}},
             {"plan": {}}]  # a cell from before plans recorded it
    assert cell_precisions(cells) == ["bf16", "fp32"]
    assert cell_precisions(cells[:1]) == ["fp32"] and cell_precisions([]) == []


def test_compare_gives_the_difference_and_its_p_per_column():
    cells = [{"row": row, "seed": s, "scores": {"F1-All": base + s, "D1-All": 1.0}}
             for row, base in (("gt", 10.0), ("px-then-gt", 5.0)) for s in range(3)]
    c = compare(aggregate(cells), "Px→Gt", "Gt")
    assert c["F1-All"]["delta"] == pytest.approx(-5.0) and c["F1-All"]["p"] == pytest.approx(0.1)
    assert c["F1-All"]["seed_counts"] == [3, 3]
    assert c["D1-All"] == {"delta": 0.0, "p": 1.0, "seed_counts": [3, 3]}
    assert set(c) == {"F1-All", "D1-All"}


@pytest.mark.parametrize(("extras", "expect"), [({"consistent_flow": True}, True),
                                                 ({"consistent_optical": True}, False),  # names no component
                                                 ({}, False), (None, False)])  # None: no multiview rows
def test_masked_row_runs_only_when_training_can_mask(monkeypatch, extras, expect):
    """The masked row is planned when the first multiview row has extras that training masks with (and_extras):
    an extra that merely starts with the prefix is not enough, since training would then fail."""
    import distill.labels.store
    from distill.labels.schema import Labels
    from distill.reproduce.run import _has_masks

    z = np.zeros((2, 3), np.float32)
    row = None if extras is None else Labels(
        d1=z, d2=z, flow=np.zeros((2, 3, 2), np.float32), valid={c: z > -1 for c in ("d1", "d2", "flow")},
        extras={k: np.full((2, 3), v) for k, v in extras.items()})

    class Store:
        def __init__(self, path):
            pass

        def ids(self, split):
            return [] if row is None else ["000000_10"]

        def read(self, sid):
            return row

    monkeypatch.setattr(distill.labels.store, "LabelStore", Store)
    assert _has_masks(Path("labels")) is expect


def test_validations_per_stage_enter_the_key_of_two_stage_cells_only(tmp_path):
    from dataclasses import replace

    from distill.reproduce.cells import CellContext, cell_key
    from distill.reproduce.presets import get_preset

    CPU = get_preset("cpu")
    init = tmp_path / "init.pt"
    init.write_bytes(b"weights")
    over_cell = replace(CPU.train, val_per_stage=False)
    ctx = CellContext(tmp_path, tmp_path, tmp_path, tmp_path, init, "tiny", "ablation", over_cell, (0, 1), (2,),
                      "cpu", 0, "labels")
    row = next(r for r in ROWS if r.key == "px-then-gt")
    assert "stage_val_points" not in cell_key(ctx, row, 0)  # the cells run without it keep their keys
    per_stage = replace(ctx, knobs=replace(CPU.train, val_per_stage=True))
    assert cell_key(per_stage, row, 0) == {**cell_key(ctx, row, 0), "stage_val_points": CPU.train.val_points}
    gt = next(r for r in ROWS if r.key == "gt")  # one stage: the same validations, the same cell
    assert cell_key(per_stage, gt, 0) == cell_key(ctx, gt, 0)


@pytest.mark.parametrize("command", ["table2", "gt-scarcity"])
def test_print_config_round_trips_and_set_overrides(cli, tmp_path, command):
    """--print-config prints the resolved recipe; --preset of that file prints the same bytes; --set changes one key;
    nothing is written."""
    out = tmp_path / "out"
    first = cli("reproduce", command, "--out", out, "--preset", "cpu", "--set", "seeds=6", "--set",
                "train.steps=600", "--set", "synth.sequences=20", "--print-config")
    assert first.code == 0, first.stderr
    assert "seeds = 6" in first.stdout and "steps = 600" in first.stdout and "sequences = 20" in first.stdout
    printed = tmp_path / "mine.toml"
    printed.write_text(first.stdout)
    again = cli("reproduce", command, "--out", out, "--preset", printed, "--print-config")
    assert again.code == 0 and again.stdout == first.stdout and not out.exists()
    for bad, says in (("train.stepz=1", "--set: unknown key train.stepz"), ("seeds", "--set seeds: expected KEY"),
                      ("train.lr0=nan", "--set: train.lr0 must be a finite number"),
                      ("synth.sequences=0", "--set: synth.sequences must be in [1, 999999], got 0"),
                      ("train.lr0=1e300", "--set: train.lr0 must be in (0, 1], got 1e+300")):
        r = cli("reproduce", command, "--out", out, "--preset", "cpu", "--set", bad, "--print-config")
        assert r.code == 2 and len(r.stderr.strip().splitlines()) == 1 and says in r.stderr, (bad, r.stderr)
