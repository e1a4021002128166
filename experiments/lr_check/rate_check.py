"""Choose a preset's learning rate and length by the convergence rule, on training sequences held out of the cells.

    python experiments/lr_check/rate_check.py --out runs/table2_cpu_st --preset cpu-translations-student \\
        --root runs/table2_cpu/kitti [--rows gt,px,px-then-gt] > docs/results/cpu_lr_check/student_rates.json

Collects the plain cells of ``experiments/lr_check/lr_check.py`` in OUT (no probe, the preset's start and GT share), one
per row, rate, length (``--steps``) and lr halvings (``--halvings``) at seed 0, and names what the preset should
train: **the shortest length at which some setting's cells of every row meet the convergence rule, and at that
length the largest rate** (at a tie, the official halvings)
(distill.training.curves: the last 20 % of each stage improve held-out D1-all and Fl-all by < 5 % relative). The rule
decides, not the lower error: a cell that still falls has not shown where it ends; the shortest length keeps the
table within its budget. The cells validate on the last 20 training sequences (140-159), never on Table 2's
held-out 160-199, so the rate is chosen before the table is looked at. Cells with another GT share
or GT-stage rate (``other_cells``) and of other seeds (``replicates``) are listed apart; the choice does not read them.
``proxies_on_validation`` scores the proxies of the same pairs (experiments/proxy_probes/proxy_probes.py), and each
summary row's ``over_proxies`` is its error over theirs.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # this checkout, not an installed copy

COLUMNS = ("F1-All", "D1-All", "D2-All", "SF-All")


Setting = tuple  # (steps, lr0, halvings): halvings a tuple of fractions, or None for the official 0.5, 0.7, 0.9


def choose(converged: dict[Setting, dict[str, bool]], rows: list[str]) -> Setting | None:
    """(steps, lr0, halvings): the shortest length at which some setting's cells of every row converged, there the
    largest rate, and at a tie the official halvings; None if no setting has them all.
    ``converged[(steps, lr0, halvings)][row]``: that cell's verdict."""
    ok = [key for key, conv in converged.items() if all(conv.get(r) is True for r in rows)]
    return min(ok, key=lambda k: (k[0], -k[1], k[2] is not None, k[2] or ())) if ok else None


def with_earlier(cells: list[dict], earlier: Path | None) -> list[dict]:
    """``cells`` and those of an earlier output of this script (its cells, replicates and other cells) whose folder
    is not among them, ordered by row and folder as checked_cells orders them."""
    if earlier is None:
        return cells
    rec = json.loads(earlier.read_text())
    folders = {(c["row"], c["folder"]) for c in cells}
    old = [c for key in ("cells", "replicates", "other_cells") for c in rec.get(key, [])
           if (c["row"], c["folder"]) not in folders]
    for c in old:  # JSON holds lists; files written before the halvings were a setting hold none (the official)
        c["halvings"] = tuple(c["halvings"]) if c.get("halvings") is not None else None
    return sorted(cells + old, key=lambda c: (c["row"], c["folder"]))


def listed(cells: list[dict]) -> list[dict]:
    """The cells as the output lists them: without their keys (each a copy of its sequence lists; the folder and
    the settings say what differs)."""
    return [{k: v for k, v in c.items() if k != "key"} for c in cells]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="the table's OUT (lr_check cells)")
    ap.add_argument("--preset", required=True)
    ap.add_argument("--root", type=Path, required=True, help="the table's --root")
    ap.add_argument("--rows", default="gt,px,px-then-gt", help="the rows every chosen rate must converge in")
    ap.add_argument("--val", default="140-159", help="the cells' validation sequences (lr_check --val 20)")
    ap.add_argument("--with", dest="earlier", type=Path, default=None,
                    help="an earlier output of this script whose cells count too (a cell of OUT wins over the same "
                         "folder there): checks run where OUT is gone are not lost")
    args = ap.parse_args()

    from distill.kitti.sequences import parse_sequences
    from distill.machine import machine
    from experiments.lr_check.lr_check import checked_cells
    from experiments.proxy_probes.proxy_probes import proxy_scores
    from experiments.recipes import table_recipe

    knobs, rows = table_recipe(args.preset).train, args.rows.split(",")
    plain, other, replicates = [], [], []
    for cell in with_earlier(checked_cells(args.out, args.preset, args.root), args.earlier):
        if cell["probe"] or cell["init"] or cell["row"] not in rows:
            continue
        changed = cell["gt_fraction"] != knobs.gt_fraction or cell.get("stage2_lr") not in (None, knobs.stage2_lr)
        (other if changed else replicates if cell["seed"] else plain).append(cell)
    converged: dict[Setting, dict[str, bool]] = {}
    for c in plain:
        converged.setdefault((c["steps"], c["lr0"], c["halvings"]), {})[c["row"]] = c["convergence"]["converged"]
    choice = choose(converged, rows)
    proxies = proxy_scores(args.out / "labels" / "proxies", args.root, parse_sequences(args.val))
    summary = [{"row": c["row"], "steps": c["steps"], "lr0": c["lr0"], "halvings": c["halvings"],
                "gt_fraction": c["gt_fraction"], "stage2_lr": c.get("stage2_lr"),
                "seed": c["seed"],
                **{k: round(c["final_scores"][k], 2) for k in COLUMNS},
                "over_proxies": {k: round(c["final_scores"][k] / proxies[k], 2) for k in ("F1-All", "D1-All")},
                "converged": c["convergence"]["converged"],
                "tail_gain": {k: c["convergence"][k] for k in ("D1-all", "Fl-all")},
                "stages": [{k: s[k] for k in ("converged", "D1-all", "Fl-all")}
                           for s in c["convergence"].get("stages", [])]} for c in plain + replicates + other]
    print(json.dumps({"what": f"plain cells of preset {args.preset} validated on training sequences held out of "
                      "them (experiments/lr_check/lr_check.py), per row, rate and length; the choice is the shortest "
                      "length at which some rate meets the convergence rule in every row of `rows`, and there the "
                      "largest such rate", "command": " ".join(sys.argv), "machine": machine(), "rows": rows,
                      "preset": {"steps": knobs.steps, "lr0": knobs.lr0, "halvings": knobs.halvings},
                      "choice": dict(zip(("steps", "lr0", "halvings"), choice, strict=True)) if choice else None,
                      "proxies_on_validation": proxies, "summary": summary,
                      "cells": listed(plain), "replicates": listed(replicates), "other_cells": listed(other)},
                     indent=1))


if __name__ == "__main__":
    main()
