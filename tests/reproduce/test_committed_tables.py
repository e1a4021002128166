"""Every committed Table 2 (docs/results/table2_*/results.json) was trained with the settings its preset gives today.

A preset changed without re-running its table would leave README and docs/results.md numbers that
`distill reproduce table2` no longer reproduces: the cells' keys would differ and every cell would be trained again.
"""

import json
from dataclasses import replace
from pathlib import Path

import pytest

from distill.reproduce.cells import ROWS
from distill.student.pretrained import pretrained_path
from experiments.recipes import table_recipe

REPO = Path(__file__).resolve().parents[2]
RESULTS = REPO / "docs" / "results"
# folder -> the preset that reproduces it (table2_cpu_no_ema: cpu-crop256 with ema 0, no preset of its own)
TABLES = {
    "table2_cpu": "cpu",
    "table2_cpu_fixed_ema": "cpu-fixed-ema",
    "table2_cpu_frame": "cpu-frame",
    "table2_cpu_crop256": "cpu-crop256",
    "table2_cpu_translations": "cpu-translations",
    "table2_cpu_translations_300": "cpu-translations-300",
    "table2_cpu_translations_student": "cpu-translations-student",
    "table2_cpu_translations_student_1500": "cpu-translations-student-1500",
    "table2_cpu_translations_student_1500_own": "cpu-translations-student-1500-own",  # gt-scarcity alone
    "table2_cpu_240": "cpu-240",
}
ROW = {r.key: r for r in ROWS}


def preset(name: str):
    """A shipped recipe by name, else the study's recipe file experiments/tables/<name>.toml."""
    return table_recipe(name)


def _cells(folder: str) -> list[dict]:
    cells = []
    for name in ("results.json", "scarcity.json"):
        path = RESULTS / folder / name
        if path.exists():
            cells += json.loads(path.read_text())["cells"]
    return cells


def test_every_committed_table_has_a_preset():
    assert {p.name for p in RESULTS.glob("table2_*")} - {"table2_cpu_no_ema"} == set(TABLES)


@pytest.mark.parametrize("folder", sorted(TABLES))
def test_cells_match_their_preset(folder):
    recipe = preset(TABLES[folder])
    cells = _cells(folder)
    assert cells
    init_sha = pretrained_path(recipe.shipped_init)[1]["sha256"] if recipe.shipped_init else None
    for cell in cells:
        key, row = cell["key"], ROW[cell["row"]]
        assert key["train"] == json.loads(json.dumps(recipe.train.schedule_config(row.schedule, row.valid_with))), \
            (folder, cell["row"], cell["seed"])
        two_stage = "gt_steps" in key["train"]
        assert key.get("stage_val_points") == (recipe.train.val_points if two_stage and recipe.train.val_per_stage
                                               else None), (folder, cell["row"])
        if init_sha:
            assert key["init_sha256"] == init_sha, (folder, cell["row"])
    if not (RESULTS / folder / "results.json").exists():
        return
    results = json.loads((RESULTS / folder / "results.json").read_text())
    assert len({c["seed"] for c in results["cells"]}) == recipe.seeds
    # the proxies came from the preset's teacher, with its options (num_disparities, the weights' name)
    assert results["teacher"] == recipe.teacher
    assert results["provenance"]["proxies"]["teacher_kwargs"] == recipe.teacher_kwargs


def test_the_1500_step_network_teacher_preset_trains_what_rate_check_chose():
    """cpu-translations-student-1500 is the setting experiments/lr_check/rate_check.py chose on the validation split; a
    preset changed without a new check would no longer be the chosen one."""
    rates = json.loads((RESULTS / "cpu_lr_check" / "student_rates.json").read_text())
    chosen, base = preset("cpu-translations-student-1500"), preset("cpu-translations-student")
    choice = rates["choice"]
    knobs = chosen.train
    assert (knobs.steps, knobs.lr0, list(knobs.halvings)) == (choice["steps"], choice["lr0"], choice["halvings"])
    assert replace(knobs, steps=base.train.steps, lr0=base.train.lr0, halvings=None) == base.train
    assert (chosen.teacher, chosen.teacher_kwargs, chosen.shipped_init) == (base.teacher, base.teacher_kwargs,
                                                                           base.shipped_init)


@pytest.mark.parametrize("folder", sorted(p.parent.name for p in RESULTS.glob("*/scarcity.json")))
def test_scarcity_points_are_the_summary_of_their_cells(folder):
    """Every gt-scarcity point (docs/results.md's overview and the plot read them) is what
    distill.reproduce.scarcity.summarise makes of the committed cells, and the verdict is theirs."""
    from distill.reproduce.scarcity import summarise

    sweep = json.loads((RESULTS / folder / "scarcity.json").read_text())
    assert json.loads(json.dumps(summarise(sweep["cells"]))) == sweep["points"]
    assert sweep["all_converged"] == all(c.get("convergence", {}).get("converged") is True for c in sweep["cells"])
    assert {c["gt_count"] for c in sweep["cells"]} == set(sweep["counts"])


def test_the_own_schedule_preset_changes_px_then_gt_alone():
    """cpu-translations-student-1500-own is the 1500 preset with the GT-stage rate chosen on the validation split
    (cpu_lr_check/stage2_own.json): every other row keeps its key, so its Gt cells are the 1500 preset's."""
    own, base = preset("cpu-translations-student-1500-own"), preset("cpu-translations-student-1500")
    assert own.train.stage2_lr == "own" and replace(own.train, stage2_lr=base.train.stage2_lr) == base.train
    assert replace(own, name=base.name, train=base.train, scarcity_counts=base.scarcity_counts, cost=base.cost) == base
    for row in ROWS:
        same = own.train.schedule_config(row.schedule, row.valid_with) == base.train.schedule_config(row.schedule,
                                                                                                  row.valid_with)
        assert same == (row.schedule != "px-then-gt"), row.key
    # the choice's evidence (validation split): own below continue on F1 in every seed that has both, at these knobs
    knobs = (base.train.steps, base.train.lr0, list(base.train.halvings))

    def f1(name: str, stage2_lr: str | None) -> dict[int, float]:
        summary = json.loads((RESULTS / "cpu_lr_check" / name).read_text())["summary"]
        return {c["seed"]: c["F1-All"] for c in summary if c["row"] == "px-then-gt" and c.get("stage2_lr") == stage2_lr
                and (c["steps"], c["lr0"], c["halvings"]) == knobs}

    own_f1, continue_f1 = f1("stage2_own.json", "own"), f1("student_rates.json", None)  # None: the default, continue
    assert len(own_f1.keys() & continue_f1.keys()) >= 3
    assert all(own_f1[s] < continue_f1[s] for s in own_f1.keys() & continue_f1.keys())


@pytest.mark.parametrize("name", ["overview", "scarcity"])
def test_the_results_overviews_are_read_off_the_committed_results(name):
    """docs/results.md's overview tables are what distill.reproduce.overview writes from docs/results, not typed in."""
    import re

    from distill.reproduce.overview import overview, scarcity

    page = (RESULTS.parent / "results.md").read_text()
    m = re.search(rf"<!-- {name}: python -m distill.reproduce.overview docs/results ?(.*?) -->\n(.*?)<!-- /{name} -->",
                  page, re.S)
    assert m, f"docs/results.md has no {name} block"
    folders = m.group(1).split()
    assert m.group(2) == (scarcity(RESULTS, folders) if folders else overview(RESULTS))


def test_the_readme_headline_table_is_read_off_its_results():
    """The README's one results table (rows, Px→Gt against Gt, the machine) is what
    `python -m distill.reproduce.overview docs/results --headline FOLDER` writes from that folder's results.json."""
    import re

    from distill.reproduce.overview import headline

    readme = (RESULTS.parents[1] / "README.md").read_text()
    blocks = re.findall(r"<!-- headline: python -m distill.reproduce.overview docs/results --headline (\S+) -->\n"
                        r"(.*?)<!-- /headline -->", readme, re.S)
    assert len(blocks) == 1, "README has no headline block, or more than one"
    ((folder, text),) = blocks
    assert folder in TABLES and text == headline(RESULTS, folder)
    machine = json.loads((RESULTS / folder / "results.json").read_text())["machine"]
    assert machine["cpu_model"] in text and machine["torch"] in text


def test_the_headline_command_prints_the_block(capsys):
    from distill.reproduce.overview import headline, main

    assert main([str(RESULTS), "--headline", "table2_cpu"]) == 0
    assert capsys.readouterr().out == headline(RESULTS, "table2_cpu")
    assert main([str(RESULTS), "--headline", "table2_nope"]) == 1
    assert capsys.readouterr().err == f"error: {RESULTS / 'table2_nope' / 'results.json'}: No such file or directory\n"


def test_the_overview_command_says_what_is_missing_in_one_line(tmp_path, capsys):
    from distill.reproduce.overview import main, overview

    assert main([str(RESULTS)]) == 0 and capsys.readouterr().out == overview(RESULTS)
    assert main([str(tmp_path / "none")]) == 1
    assert capsys.readouterr().err == f"error: {tmp_path / 'none'}: not a folder of results\n"
    assert main([str(RESULTS), "table2_nope"]) == 1
    assert capsys.readouterr().err == f"error: {RESULTS / 'table2_nope' / 'scarcity.json'}: No such file or directory\n"
    (tmp_path / "table2_x").mkdir()
    (tmp_path / "table2_x" / "results.json").write_text("{}")
    assert main([str(tmp_path)]) == 1
    assert capsys.readouterr().err.startswith(f"error: {tmp_path}: a results file is not as `distill reproduce` "
                                              "writes it")


def test_the_gt_stage_check_is_read_off_the_table_it_names():
    """stage2_own.json (experiments/heldout_check/heldout_check.py) sets the 1500 table's Px→Gt cells with the GT stage
    on its own schedule beside that table: its comparisons are the committed table's values, recomputed, and every cell
    repeated its seed's proxy stage exactly, so each pair differs only in the GT stage."""
    from distill.reproduce.table import compare, paired_p

    folder = RESULTS / "table2_cpu_translations_student_1500"
    check = json.loads((folder / "stage2_own.json").read_text())
    table = json.loads((folder / "results.json").read_text())
    assert check["table"] == "docs/results/table2_cpu_translations_student_1500/results.json"
    (group,) = check["groups"]
    assert group["row"] == "px-then-gt" and group["knobs"]["stage2_lr"] == "own"
    assert group["seeds"] == table["seeds"]
    rows = [*table["rows"], {"label": group["label"], "stats": group["stats"]}]
    assert group["against"] == {r["label"]: compare(rows, group["label"], r["label"]) for r in table["rows"]}
    twins = {c["seed"]: c["scores"] for c in table["cells"] if c["row"] == "px-then-gt"}
    for col, pair in group["paired_with_its_row"].items():
        mine = group["stats"][col]["seeds"]
        assert pair["diffs"] == pytest.approx([m - twins[s][col] for m, s in zip(mine, pair["seeds"], strict=True)])
        assert pair["p"] == paired_p(pair["diffs"])
    assert [(r["seed"], r["max_abs_diff"]) for r in check["reproduced"]] == [(s, 0.0) for s in table["seeds"]]
