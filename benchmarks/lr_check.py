"""Choose the cpu preset's learning rate without looking at Table 2's held-out sequences.

One cell of a Table 2 row, trained as `distill reproduce table2 --preset cpu` trains it (same tree, labels,
init, steps, schedule), except that the last ``--val`` training sequences are taken out of training and
serve as the held-out set: the learning curve (RUN/val.jsonl) and the convergence verdict of
students.curves are read on them. Run after the table's labels exist in OUT (`reproduce table2` prepares
them first):

    python benchmarks/lr_check.py --out runs/table2_cpu --row px --lr 1e-4 --threads 1

Writes OUT/lr_check/<row>/lr<lr>/cell.json (the cell record, curve and verdict included).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # this checkout, not an installed copy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="the table's OUT (prepared tree and labels)")
    ap.add_argument("--root", type=Path, default=None, help="the table's --root (default: the tree in OUT)")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--row", default="px", help="a Table 2 row key (gt, px, px+gt, px-then-gt)")
    ap.add_argument("--lr", type=float, required=True, help="lr0 of the cell")
    ap.add_argument("--val", type=int, default=20, help="training sequences held out for validation")
    ap.add_argument("--steps", type=int, default=0, help="steps of the cell (0: the preset's)")
    ap.add_argument("--gt-fraction", type=float, default=None,
                    help="Px→Gt: the GT stage's share of the steps (default: the preset's)")
    ap.add_argument("--ema", type=float, default=None, help="decay of the weights' average (default: the preset's)")
    ap.add_argument("--ema-warmup", choices=("on", "off"), default=None,
                    help="ramp the average's decay up from each stage's start (default: the preset's)")
    ap.add_argument("--stage2-lr", default=None, help="Px→Gt's GT-stage lr: continue, restart or a factor "
                    "(default: the preset's)")
    ap.add_argument("--stage-val", choices=("on", "off"), default=None,
                    help="the cell's validations in each stage instead of over the cell (default: the preset's)")
    ap.add_argument("--init", type=Path, default=None, help="the cells' initial student (default: the preset's)")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()

    import torch

    from distill.reproduce.cells import ROWS, run_cell
    from distill.reproduce.presets import get_preset
    from distill.reproduce.run import Table2Request, prepare

    torch.set_num_threads(args.threads)
    preset = get_preset(args.preset)
    prep = prepare(Table2Request(preset=args.preset, out=args.out, root=args.root), preset, print)
    train = prep.ctx.train_sequences
    ctx = dataclasses.replace(prep.ctx, train_sequences=train[:-args.val], heldout=train[-args.val:],
                              knobs=dataclasses.replace(preset.train, lr0=args.lr,
                                                        steps=args.steps or preset.train.steps,
                                                        gt_fraction=args.gt_fraction or preset.train.gt_fraction,
                                                        ema=preset.train.ema if args.ema is None else args.ema,
                                                        ema_warmup=(preset.train.ema_warmup if args.ema_warmup is None
                                                                    else args.ema_warmup == "on"),
                                                        stage2_lr=args.stage2_lr or preset.train.stage2_lr,
                                                        val_per_stage=(args.stage_val == "on" if args.stage_val
                                                                       else preset.train.val_per_stage)),
                              init=args.init or prep.ctx.init)
    row = next(r for r in ROWS if r.key == args.row)
    gt = "" if ctx.knobs.gt_fraction == preset.train.gt_fraction else f"_gt{ctx.knobs.gt_fraction:g}"
    name = ((f"{args.preset}_" if args.preset != "cpu" else "")  # the folder of another preset's check is its own
            + f"lr{args.lr:g}_steps{ctx.knobs.steps}{gt}_ema{ctx.knobs.ema or 0:g}{'w' if ctx.knobs.ema_warmup else ''}"
            f"_stage2{ctx.knobs.stage2_lr}" + ("_stageval" if ctx.knobs.val_per_stage else "")
            + (f"_init-{args.init.stem}" if args.init else ""))
    cell = args.out / "lr_check" / row.key / name
    rec = run_cell(ctx, row, 0, print, cell=cell)
    print(json.dumps({"row": row.key, "init": str(ctx.init), "lr0": args.lr, "steps": ctx.knobs.steps,
                      "gt_fraction": ctx.knobs.gt_fraction,
                      "ema": ctx.knobs.ema, "ema_warmup": ctx.knobs.ema_warmup, "stage2_lr": ctx.knobs.stage2_lr,
                      "validation": list(ctx.heldout), "scores": rec["scores"],
                      "convergence": rec["convergence"]}, indent=1))


if __name__ == "__main__":
    main()
