"""Set Table 2's cells with a changed knob beside a committed table, over their seeds, on its held-out set.

    python experiments/heldout_check/heldout_check.py --out runs/table2_cpu_st1500 \\
        --preset cpu-translations-student-1500 --root runs/table2_cpu/kitti \\
        --table docs/results/table2_cpu_translations_student_1500/results.json \\
        > docs/results/table2_cpu_translations_student_1500/stage2_own.json

The cells are those of ``experiments/lr_check/lr_check.py --val 0`` in OUT/lr_check_heldout/: each is one of the table's
cells (same tree, labels, start, training and held-out sequences, seed) with the knobs its folder names changed,
chosen first on a validation split of the training sequences. They are grouped by row and setting; each group's
mean over its seeds is compared with every row of the table (distill.reproduce.table.compare: the difference of
the means, < 0 when the group is better, and the two-sided exact permutation p over the seeds), and with its own
row's cells of the same seeds pair by pair (the exact sign-flip p: where a seed fixes everything but the knob,
the pairs show what the spread over seeds hides). A cell whose key differs from the table's in anything but its
training knobs and seed is refused (exit 1): it would not be the same experiment. ``reproduced`` lists, for each
cell that repeats what a table cell ran, the largest difference: of the scores where nothing changed, of the proxy
stage's validations where only the GT stage's rate did.
"""

from __future__ import annotations

import argparse
import json
import re
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # this checkout, not an installed copy

METRICS = ("D1-all", "D2-all", "Fl-all", "SF-all")  # the validations' columns compared by reproduced()
SAME = ("variant", "init_sha256", "labels", "train_sequences", "heldout")  # what makes a cell the table's experiment


def setting(folder: str) -> str:
    """The folder's name without its seed: the cells of one setting share it."""
    return re.sub(r"_seed\d+$", "", folder)


def check_same_experiment(cells: list[dict], table_cells: list[dict]) -> None:
    """SystemExit(1) naming the first cell whose key differs from the table's cells in one of SAME."""
    want = {k: table_cells[0]["key"].get(k) for k in SAME}
    for c in cells:
        for k in SAME:
            if c["key"].get(k) != want[k]:
                sys.exit(f"heldout_check: {c['row']}/{c['folder']}: its {k} differs from the table's cells "
                         "(not the table's experiment)")


def paired(mine: list[dict], table_cells: list[dict]) -> dict:
    """Per column, the cells against the table's cells of their row and seed: the per-seed differences (points,
    < 0: the cells are better), their mean and the exact sign-flip p (distill.reproduce.table.paired_p). The seed
    fixes the start's data order and, for Px→Gt with only its GT stage changed, the whole proxy stage, so each
    seed's pair differs only by the knob."""
    from distill.reproduce.table import paired_p

    twins = {c["seed"]: c for c in table_cells if c["row"] == mine[0]["row"]}
    common = [c for c in mine if c["seed"] in twins]
    out = {}
    for col in (mine[0]["final_scores"] if common else ()):
        diffs = [c["final_scores"][col] - twins[c["seed"]]["scores"][col] for c in common]
        out[col] = {"delta": statistics.fmean(diffs), "p": paired_p(diffs), "diffs": diffs,
                    "seeds": [c["seed"] for c in common]}
    return out


def groups(cells: list[dict], table: dict) -> list[dict]:
    """One entry per row and setting: its knobs, per-seed scores and verdicts, its comparison with each row of the
    table over the seeds (unpaired) and with its own row seed by seed (paired)."""
    from distill.reproduce.table import aggregate, compare

    out = []
    for row, name in sorted({(c["row"], setting(c["folder"])) for c in cells}):
        mine = sorted((c for c in cells if c["row"] == row and setting(c["folder"]) == name), key=lambda c: c["seed"])
        (agg,) = aggregate([{"row": row, "seed": c["seed"], "scores": c["final_scores"]} for c in mine])
        label = f"{agg['label']} ({name})"
        rows = [*table["rows"], {**agg, "label": label}]
        out.append({"row": row, "setting": name, "label": label,
                    "knobs": {k: mine[0][k] for k in ("lr0", "steps", "gt_fraction", "halvings", "stage2_lr")},
                    "seeds": [c["seed"] for c in mine], "commands": [c["command"] for c in mine],
                    "stats": agg["stats"],
                    "converged": {f"seed{c['seed']}": c["convergence"]["converged"] for c in mine},
                    "tail_gains": {f"seed{c['seed']}": [{k: s[k] for k in ("D1-all", "Fl-all")}
                                                        for s in c["convergence"].get("stages", [c["convergence"]])]
                                   for c in mine},
                    "seconds_train": [c["seconds"].get("train") for c in mine],
                    "against": {r["label"]: compare(rows, label, r["label"]) for r in table["rows"]},
                    "paired_with_its_row": paired(mine, table["cells"])})
    return out


def reproduced(cells: list[dict], table_cells: list[dict]) -> list[dict]:
    """Cells that repeat what one of the table's cells ran: the largest absolute difference (points) of their
    scores where the key is the table cell's, or of their proxy stage's validations where only the GT stage's rate
    (``stage2_lr``) differs, so that the two share that stage."""
    def canon(key: dict, drop_stage2: bool = False) -> str:
        train = {k: v for k, v in key["train"].items() if not (drop_stage2 and k == "stage2_lr")}
        return json.dumps({**key, "train": train}, sort_keys=True)

    whole = {canon(c["key"]): c for c in table_cells}
    first = {canon(c["key"], True): c for c in table_cells if "stage2_lr" in c["key"]["train"]}
    out = []
    for c in cells:
        base = {"row": c["row"], "seed": c["seed"], "folder": c["folder"]}
        if (twin := whole.get(canon(c["key"]))) is not None:
            out.append({**base, "what": "scores", "max_abs_diff": max(abs(c["final_scores"][k] - twin["scores"][k])
                                                                      for k in twin["scores"])})
        elif (twin := first.get(canon(c["key"], True))) is not None:
            theirs = {p["step"]: p for p in twin["curve"] if p["stage"] == 0}
            mine = [p for p in c["curve"] if p["stage"] == 0 and p["step"] in theirs]
            out.append({**base, "what": f"proxy stage, {len(mine)} validations",
                        "max_abs_diff": max((abs(p[k] - theirs[p["step"]][k]) for p in mine for k in METRICS),
                                            default=None)})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="the OUT of the lr_check --val 0 cells")
    ap.add_argument("--preset", required=True, help="the table's preset (the cells' folder names start with it)")
    ap.add_argument("--root", type=Path, required=True, help="the table's --root")
    ap.add_argument("--table", type=Path, required=True, help="the committed table's results.json")
    args = ap.parse_args()
    try:
        table = json.loads(args.table.read_text())
    except (OSError, ValueError) as e:
        sys.exit(f"heldout_check: --table {args.table}: not a reproduce table2 results.json ({e})")
    if not (isinstance(table, dict) and table.get("cells") and table.get("rows")):
        sys.exit(f"heldout_check: --table {args.table}: not a reproduce table2 results.json (no cells or rows)")
    table_cells = table["cells"]
    if table.get("preset") != args.preset:
        sys.exit(f"heldout_check: --table {args.table} is preset {table.get('preset')!r}, not {args.preset!r}")

    from distill.machine import machine
    from experiments.lr_check.lr_check import checked_cells

    cells = checked_cells(args.out, args.preset, args.root, base="lr_check_heldout")
    if not cells:
        sys.exit(f"heldout_check: --out {args.out}: no finished lr_check --val 0 cells of preset {args.preset}")
    check_same_experiment(cells, table_cells)
    print(json.dumps({"what": f"cells of Table 2 (preset {args.preset}) with changed knobs, trained on its training "
                      "sequences and scored on its held-out set (experiments/lr_check/lr_check.py --val 0), against "
                      "the rows of the committed table", "command": " ".join(sys.argv), "machine": machine(),
                      "table": str(args.table), "groups": groups(cells, table),
                      "reproduced": reproduced(cells, table_cells)}, indent=1, ensure_ascii=False))


if __name__ == "__main__":
    main()
