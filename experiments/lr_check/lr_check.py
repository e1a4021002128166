"""Choose the cpu preset's learning rate without looking at Table 2's held-out sequences, then measure the choice.

One cell of a Table 2 row, trained as `distill reproduce table2 --preset cpu` trains it (same tree, labels,
init, steps, schedule), except that the last ``--val`` training sequences are taken out of training and
serve as the held-out set: the learning curve (RUN/val.jsonl) and the convergence verdict of
distill.training.curves are read on them. Run after the table's labels exist in OUT (`reproduce table2` prepares
them first):

    python experiments/lr_check/lr_check.py --out runs/table2_cpu --row px --lr 1e-4 --threads 1

Writes OUT/lr_check/<row>/lr<lr>/cell.json (the cell record, curve and verdict included).

``--val 0`` measures a setting once it has been chosen that way: the cell is then Table 2's own (every training
sequence, scored on the table's held-out set) with the knobs changed, in OUT/lr_check_heldout/, and
experiments/heldout_check/heldout_check.py sets such cells beside a committed table's rows.

``--probe`` changes one thing of the cell to test why proxy rows level off (docs/reproduce.md):
  region    proxies only where the synthetic tree's LiDAR-like GT can exist (rows ≥ lidar_top·H and depth
            ≤ lidar_range, the depth from the proxy's own D1), so the loss sees the region the scores count;
  pair10    proxies of the pairs 10→11 only (the GT's pair), so the proxies' pairs are the held-out ones;
  const-lr  lr0 for every step (no halvings);
  clean     proxies only where they agree with the synthetic tree's dense GT of their pair (the multiview side
            folder) to 3 px, so the student never sees its teacher's outliers (an oracle: it reads GT);
  dense-gt  the dense GT of every multiview pair in place of the proxies (an oracle: how far exact labels on
            the proxies' pairs and pixels would take the student).
Each probe is a change of the cell's training plan through the library's hooks (distill.training.plan's
with_label_transform, with_items and without_halvings, handed to distill.reproduce.cells.run_cell as edit_plan):
none enters the cell's key or its run's config.toml, so the cell's folder names the probes (``_probe-...``).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))  # this checkout, not an installed copy
from distill.labels.schema import Labels  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, required=True, help="the table's OUT (prepared tree and labels)")
    ap.add_argument("--root", type=Path, default=None, help="the table's --root (default: the tree in OUT)")
    ap.add_argument("--preset", default="cpu")
    ap.add_argument("--row", default="px", help="a Table 2 row key (gt, px, px+gt, px-then-gt)")
    ap.add_argument("--lr", type=float, required=True, help="lr0 of the cell")
    ap.add_argument("--val", type=int, default=20,
                    help="training sequences held out for validation; 0: none, the cell is Table 2's own with the "
                         "changed knobs, trained on every training sequence and scored on the table's held-out "
                         "set (only after the choice was made on a validation split; OUT/lr_check_heldout/)")
    ap.add_argument("--steps", type=int, default=0, help="steps of the cell (0: the preset's)")
    ap.add_argument("--gt-fraction", type=float, default=None,
                    help="Px→Gt: the GT stage's share of the steps (default: the preset's)")
    ap.add_argument("--halvings", default=None,
                    help="fractions of the steps after which lr0 is halved, e.g. 0.35,0.55,0.75 (default: the "
                         "preset's, the official 0.5,0.7,0.9)")
    ap.add_argument("--ema", type=float, default=None, help="decay of the weights' average (default: the preset's)")
    ap.add_argument("--ema-warmup", choices=("on", "off"), default=None,
                    help="ramp the average's decay up from each stage's start (default: the preset's)")
    ap.add_argument("--stage2-lr", default=None, help="Px→Gt's GT-stage lr: continue, restart, own or a factor "
                    "(default: the preset's)")
    ap.add_argument("--stage-val", choices=("on", "off"), default=None,
                    help="the cell's validations in each stage instead of over the cell (default: the preset's)")
    ap.add_argument("--init", type=Path, default=None, help="the cells' initial student (default: the preset's)")
    ap.add_argument("--probe", default=None,
                    help="change one thing of the cell, or several joined by commas, applied in that order (see above)")
    ap.add_argument("--seed", type=int, default=0, help="the cell's seed (its folder says so unless 0)")
    ap.add_argument("--threads", type=int, default=1)
    args = ap.parse_args()
    if args.val < 0:
        ap.error(f"--val: a number of training sequences ≥ 0, got {args.val}")
    probes = args.probe.split(",") if args.probe else []
    if set(probes) - set(PROBES):
        ap.error(f"--probe: unknown {', '.join(sorted(set(probes) - set(PROBES)))}; choose from {', '.join(PROBES)}")
    if "dense-gt" in probes[1:]:  # it replaces the labels: whatever ran before it would be lost
        ap.error("--probe: dense-gt must come first (the others then change the dense GT)")

    import torch

    from distill.labels.errors import ConfigError
    from distill.reproduce.cells import ROWS, run_cell
    from distill.reproduce.run import Table2Request, prepare
    from distill.training.stages import check_halvings
    from experiments.recipes import table_recipe

    try:  # checked before the tree and labels are prepared, not when the cell's schedule is built
        halvings = check_halvings(tuple(float(f) for f in args.halvings.split(","))) if args.halvings else None
    except (ValueError, ConfigError) as e:
        ap.error(f"--halvings: increasing fractions in (0, 1) joined by commas, got {args.halvings!r} ({e})")
    torch.set_num_threads(args.threads)
    preset = table_recipe(args.preset)
    prep = prepare(Table2Request(preset=preset, out=args.out, root=args.root), preset, print)
    if {"region", "clean", "dense-gt"} & set(probes) and preset.synth is None:
        ap.error(f"--probe {args.probe}: preset {args.preset} has no synthetic tree (its GT region is unknown)")
    # each changes what the one before left, so dense-gt,region masks the dense GT
    edits = [probe_edit(probe, preset.synth, args.root or prep.ctx.root) for probe in probes]
    train = prep.ctx.train_sequences
    if args.val >= len(train):
        ap.error(f"--val: 0 to {len(train) - 1} training sequences, got {args.val}")
    split = ({"train_sequences": train[:-args.val], "heldout": train[-args.val:]} if args.val
             else {"train_sequences": train, "heldout": prep.ctx.heldout})
    ctx = dataclasses.replace(prep.ctx, **split,
                              knobs=dataclasses.replace(preset.train, lr0=args.lr,
                                                        steps=args.steps or preset.train.steps,
                                                        gt_fraction=args.gt_fraction or preset.train.gt_fraction,
                                                        ema=preset.train.ema if args.ema is None else args.ema,
                                                        ema_warmup=(preset.train.ema_warmup if args.ema_warmup is None
                                                                    else args.ema_warmup == "on"),
                                                        stage2_lr=args.stage2_lr or preset.train.stage2_lr,
                                                        halvings=halvings or preset.train.halvings,
                                                        val_per_stage=(args.stage_val == "on" if args.stage_val
                                                                       else preset.train.val_per_stage)),
                              init=args.init or prep.ctx.init)
    row = next(r for r in ROWS if r.key == args.row)
    gt = "" if ctx.knobs.gt_fraction == preset.train.gt_fraction else f"_gt{ctx.knobs.gt_fraction:g}"
    gt += "" if ctx.knobs.halvings == preset.train.halvings else f"_halv{'-'.join(f'{f:g}' for f in halvings)}"
    name = ((f"{args.preset}_" if args.preset != "cpu" else "")  # the folder of another preset's check is its own
            + f"lr{args.lr:g}_steps{ctx.knobs.steps}{gt}_ema{ctx.knobs.ema or 0:g}{'w' if ctx.knobs.ema_warmup else ''}"
            f"_stage2{ctx.knobs.stage2_lr}" + ("_stageval" if ctx.knobs.val_per_stage else "")
            + (f"_init-{args.init.stem}" if args.init else "") + (f"_probe-{'+'.join(probes)}" if probes else "")
            + (f"_seed{args.seed}" if args.seed else ""))
    cell = args.out / ("lr_check" if args.val else "lr_check_heldout") / row.key / name
    rec = run_cell(ctx, row, args.seed, print, cell=cell,
                   edit_plan=(lambda plan: functools.reduce(lambda p, edit: edit(p), edits, plan)) if edits else None)
    print(json.dumps({"row": row.key, "probe": args.probe, "init": str(ctx.init), "lr0": args.lr,
                      "steps": ctx.knobs.steps, "gt_fraction": ctx.knobs.gt_fraction,
                      "ema": ctx.knobs.ema, "ema_warmup": ctx.knobs.ema_warmup, "stage2_lr": ctx.knobs.stage2_lr,
                      "halvings": ctx.knobs.halvings, "validation": list(ctx.heldout), "scores": rec["scores"],
                      "convergence": rec["convergence"]}, indent=1))


def checked_cells(out: Path, preset: str, root: Path, base: str = "lr_check") -> list[dict]:
    """Every finished check of ``preset`` in OUT/<base>/<row>/ (``lr_check_heldout``: the ``--val 0`` cells): its
    settings as the folder name and key hold them (probe, seed, init, GT share, halvings, the GT stage's rate), the
    command that ran it (with ``--root root``), its key, final validation scores, convergence verdict, seconds and
    learning curve."""
    from experiments.recipes import table_recipe

    knobs = table_recipe(preset).train
    cells = []
    for path in sorted(out.glob(f"{base}/*/{preset}_lr*/cell.json")):
        rec, name = json.loads(path.read_text()), path.parent.name
        probe = name.split("_probe-")[1].split("_seed")[0] if "_probe-" in name else None  # "region+pair10"
        init = name.split("_init-")[1].split("_probe-")[0].split("_seed")[0] if "_init-" in name else None
        steps = int(name.split("_steps")[1].split("_")[0])
        head = name.split("_ema")[0]  # lr, steps, GT share and halvings
        gt = float(head.split("_gt")[1].split("_")[0]) if "_gt" in head else knobs.gt_fraction
        halvings = (tuple(float(f) for f in head.split("_halv")[1].split("-")) if "_halv" in head
                    else knobs.halvings)
        lr = rec["key"]["train"]["lr0"]
        stage2 = rec["key"]["train"].get("stage2_lr")  # two-stage cells only
        command = (f"python experiments/lr_check/lr_check.py --preset {preset} --root {root} --out {out} "
                   f"--row {rec['row']} --lr {lr:g}" + (f" --steps {steps}" if steps != knobs.steps else "")
                   + (f" --gt-fraction {gt:g}" if gt != knobs.gt_fraction else "")
                   + (f" --halvings {','.join(f'{f:g}' for f in halvings)}" if halvings != knobs.halvings else "")
                   + (f" --stage2-lr {stage2}" if stage2 not in (None, knobs.stage2_lr) else "")
                   + (f" --init {init}" if init else "") + (f" --probe {probe.replace('+', ',')}" if probe else "")
                   + (f" --seed {rec['seed']}" if rec["seed"] else "") + (" --val 0" if base != "lr_check" else "")
                   + " --threads 1")
        cells.append({"row": rec["row"], "lr0": lr, "steps": steps, "gt_fraction": gt, "halvings": halvings,
                      "stage2_lr": stage2, "probe": probe, "key": rec["key"],
                      "init": init, "seed": rec["seed"], "folder": name, "command": command,
                      "final_scores": rec["scores"], "convergence": rec["convergence"], "seconds": rec["seconds"],
                      "curve": rec["curve"]})
    return cells


PROBES = ("region", "pair10", "const-lr", "clean", "dense-gt")
OUTLIER_PX = 3.0  # the devkit's absolute outlier threshold


def lidar_region(d1: np.ndarray, synth) -> np.ndarray:
    """H×W bool: where the synthetic tree's LiDAR-like GT can exist (distill.synth.writer.lidar_mask), read off a
    D1 map in px: rows ≥ lidar_top·H and depth f·B/D1 ≤ lidar_range."""
    from distill.synth.rig import Rig

    rig = Rig.kitti_like(synth.width, synth.height)
    rows = np.arange(d1.shape[0])[:, None] >= int(round(synth.lidar_top * d1.shape[0]))
    return rows & (d1 >= rig.fx * rig.baseline / synth.lidar_range)


def within(labels: Labels, gt: Labels, px: float = OUTLIER_PX) -> Labels:
    """``labels`` valid only where ``gt`` is valid and they are within ``px`` of it (flow: end-point error)."""
    valid = {}
    for c in labels.valid:
        err = np.abs(labels.get(c) - gt.get(c))
        err = np.linalg.norm(err, axis=-1) if err.ndim == 3 else err
        valid[c] = labels.valid[c] & gt.valid[c] & (err <= px)
    return dataclasses.replace(labels, valid=valid)


def in_region(labels: Labels, synth) -> Labels:
    """``labels`` valid only inside :func:`lidar_region` of their own D1."""
    keep = lidar_region(labels.d1, synth)
    return dataclasses.replace(labels, valid={c: v & keep for c, v in labels.valid.items()})


def pair_items(items, t_of: dict, pair: int = 10) -> tuple:
    """A stage's StoreItems with the proxy rows of pair ``pair``→``pair``+1 only (``t_of``: proxy sample id → t)."""
    return tuple(i for i in items if i.store != "proxy" or t_of[i.sample_id] == pair)


@dataclass(frozen=True)
class ProbeLabels:
    """The label change of probe ``region``, ``clean`` or ``dense-gt`` on the proxy rows (GT rows as they are):
    a StoreSource transform (distill.training.plan.with_label_transform), picklable for any loader start method.
    ``side``: the multiview pairs' dense GT files by sample id (the synthetic tree's side folder)."""

    probe: str
    synth: object = None  # the preset's SynthConfig (region)
    side: dict | None = None  # sample id -> {GT folder: path} (clean, dense-gt)

    def __call__(self, item, labels: Labels) -> Labels:
        from distill.training.data import gt_labels

        if item.store != "proxy":
            return labels
        if self.probe == "region":
            return in_region(labels, self.synth)
        gt = gt_labels(self.side[item.sample_id])
        return gt if self.probe == "dense-gt" else within(labels, gt)


def pair10(plan):
    """The plan with the proxy rows of the pairs 10→11 only (every GT row kept)."""
    from distill.training.plan import with_items

    table = plan.stores["proxy"].table()
    t_of = dict(zip(table.column("sample_id").to_pylist(), table.column("t").to_pylist(), strict=True))
    return with_items(plan, lambda item: bool(pair_items((item,), t_of)))


def probe_edit(probe: str, synth, root):
    """The change of a cell's training plan that ``probe`` makes (run_cell's ``edit_plan``; applied in the order
    of --probe, so a label probe after dense-gt changes the dense GT)."""
    from distill.training.plan import with_label_transform, without_halvings

    if probe == "const-lr":
        return without_halvings
    if probe == "pair10":
        return pair10
    side = None
    if probe != "region":  # the multiview pairs' dense GT lies in the tree's side folder (distill.synth.writer)
        from distill.kitti import list_samples

        side = {x.sample_id: dict(x.gt) for x in list_samples(root, "multiview", usable_only=False)}
    change = ProbeLabels(probe, synth, side)
    return lambda plan: with_label_transform(plan, change)


if __name__ == "__main__":
    main()
