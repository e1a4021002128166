"""One cell of Table 2 = one (row, seed) run: train from the shared initial weights, predict, evaluate.

A cell lives in ``OUT/cells/<row>/seed<k>/``: ``run/`` (the training run, resumable; its ``config.toml`` holds
the knobs the cell trained with), ``final.pt`` (the last stage's weights), ``pred/`` (KITTI submission PNGs of the
held-out sequences) and ``cell.json``, written last (atomically): a cell with ``cell.json`` and the same key is skipped.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from distill.labels.atomic import atomic_path, write_text_atomic
from distill.labels.errors import ConfigError
from distill.labels.shard import sha256_file

if TYPE_CHECKING:
    from distill.training.plan import Plan


@dataclass(frozen=True)
class Row:
    key: str  # folder name
    label: str  # as printed in the table
    schedule: str  # distill.training.stages schedule
    valid_with: str | None = None  # Selection.valid_with for proxy stages


ROWS = (
    Row("gt", "Gt", "gt"),
    Row("px", "Px", "px"),
    Row("px+gt", "Px+Gt", "px+gt"),
    Row("px-then-gt", "Px→Gt", "px-then-gt"),
    Row("px-then-gt-masked", "Px→Gt, masked", "px-then-gt", "consistent"),
)
# table column -> devkit metric (occ = "All" in the paper)
COLUMNS = {"F1-All": "flow_occ", "D1-All": "disp_occ_0", "D2-All": "disp_occ_1", "SF-All": "scene_flow_occ"}
NOC = {"F1-Noc": "flow_noc", "D1-Noc": "disp_noc_0", "D2-Noc": "disp_noc_1", "SF-Noc": "scene_flow_noc"}


@dataclass(frozen=True)
class CellContext:
    """What every cell shares."""

    out: Path
    root: Path
    labels: Path
    gt_labels: Path
    init: Path
    variant: str
    train_preset: str
    knobs: object  # presets.TrainKnobs
    train_sequences: tuple[int, ...]
    heldout: tuple[int, ...]
    device: str
    loader_workers: int
    labels_key: str  # run keys of the label sets: a change invalidates the cells


def cell_key(ctx: CellContext, row: Row, seed: int, gt_sequences: tuple[int, ...] | None = None) -> dict:
    key = {"row": row.key, "schedule": row.schedule, "valid_with": row.valid_with, "seed": seed,
           "variant": ctx.variant, "train": ctx.knobs.schedule_config(row.schedule, row.valid_with),
           "init_sha256": sha256_file(ctx.init), "labels": ctx.labels_key,
           "train_sequences": list(ctx.train_sequences), "heldout": list(ctx.heldout)}
    if gt_sequences is not None:
        key["gt_sequences"] = list(gt_sequences)
    # only when set and only for two stages, whose curve it changes: the other cells keep their keys
    if ctx.knobs.val_per_stage and "gt_steps" in key["train"]:
        key["stage_val_points"] = ctx.knobs.val_points
    return key


def cell_precisions(cells: list[dict]) -> list[str]:
    """The precisions the cells trained at (each cell's ``plan``), sorted. The key leaves the precision out, so that
    a table resumes on another machine; ``auto`` trains bf16 only on a CPU with native bf16, and more than one value
    here means the table mixes cells of both kinds of machine."""
    return sorted({c["plan"]["precision"] for c in cells if "precision" in c.get("plan", {})})


def _atomic_json(path: Path, obj: dict) -> None:
    write_text_atomic(path, json.dumps(obj, indent=1))


def scores(result) -> dict:
    """Table columns (percent) of a distill.metrics EvalResult, All and Noc."""
    out = {}
    for col, metric in {**COLUMNS, **NOC}.items():
        if metric in result.metrics:
            out[col] = 100.0 * result.rates(metric)["all"]
    return out


def final_weights(run_dir: Path, stage: int, name: str, dest: Path) -> Path:
    """The stage's export ``run_dir/stage<stage>_<name>.pt`` (distill.student.checkpoint), hard-linked as ``dest``."""
    found = run_dir / f"stage{stage}_{name}.pt"
    if not found.is_file():
        raise ConfigError(f"{run_dir}: training finished without a stage{stage}_{name}.pt export")
    with atomic_path(dest, fsync=False) as tmp:  # a hard link of a file the run already fsynced
        os.link(found, tmp)
    return dest


def run_cell(ctx: CellContext, row: Row, seed: int, log, gt_sequences: tuple[int, ...] | None = None,
             cell: Path | None = None, edit_plan: Callable[[Plan], Plan] | None = None) -> dict | None:
    """Train, predict and evaluate one cell; returns its record (``skipped`` True when it was done), or None when
    another process is running it (distill.reproduce.lock).

    ``gt_sequences``: GT rows only from these training sequences (distill.training.plan.TrainRequest.gt_sequences);
    ``cell``: the cell's folder (default ``OUT/cells/<row>/seed<k>``); ``edit_plan``: an experiment's change of the
    cell's training plan, applied to make_plan's plan before it runs (e.g. distill.training.plan.with_items,
    with_label_transform, without_halvings). It enters neither the cell's key nor its run's config.toml, so a
    cell run with it needs a ``cell`` folder of its own that names the change (experiments/lr_check's ``--probe``).
    """
    from distill.reproduce.lock import cell_lock

    cell = cell or ctx.out / "cells" / row.key / f"seed{seed}"
    with cell_lock(cell) as mine:
        return _run_cell(ctx, row, seed, log, gt_sequences, cell, edit_plan) if mine else None


def _run_cell(ctx: CellContext, row: Row, seed: int, log, gt_sequences: tuple[int, ...] | None, cell: Path,
              edit_plan: Callable[[Plan], Plan] | None = None) -> dict:
    from distill.metrics import evaluate_dirs
    from distill.student.predict import predict_split
    from distill.training.curves import CURVE, convergence, read_curve
    from distill.training.loop import STATE
    from distill.training.plan import TrainRequest, describe, make_plan
    from distill.training.run import run
    from distill.training.stages import ScheduleConfig

    done = cell / "cell.json"
    key = cell_key(ctx, row, seed, gt_sequences)
    if done.exists():
        rec = json.loads(done.read_text())
        if rec["key"] != json.loads(json.dumps(key)):
            raise ConfigError(f"{done}: this cell was run with another configuration; use another --out")
        return {**rec, "skipped": True}
    cell.mkdir(parents=True, exist_ok=True)
    loop = {"log_every": max(1, ctx.knobs.steps // 10), "ckpt_every": max(10, ctx.knobs.steps // 4),
            "val_every": max(1, ctx.knobs.steps // ctx.knobs.val_points)}
    if ctx.knobs.val_per_stage:
        loop["stage_val_points"] = ctx.knobs.val_points
    run_dir = cell / "run"
    req = TrainRequest(schedule=row.schedule, out=run_dir, root=ctx.root, labels=ctx.labels, gt_labels=ctx.gt_labels,
                       variant=ctx.variant, preset=ctx.train_preset, train=ScheduleConfig(**key["train"]),
                       loop=loop, init=ctx.init,
                       resume=(run_dir / STATE).exists(), device=ctx.device, seed=seed,
                       train_sequences=ctx.train_sequences, val_sequences=ctx.heldout, workers=ctx.loader_workers,
                       gt_sequences=gt_sequences)
    plan = make_plan(req)
    if edit_plan is not None:
        plan = edit_plan(plan)
    log(f"cell {row.label} seed {seed}: " + "; ".join(f"{s['name']} {s['samples']} samples x {s['steps']} steps"
                                                       for s in describe(plan)["stages"]))
    t0 = time.perf_counter()
    result = run(plan, log=lambda s: log(f"  [{row.key}/seed{seed}] {s}"))
    t_train = time.perf_counter() - t0
    last = len(plan.stages) - 1
    ckpt = final_weights(run_dir, last, plan.stages[last].name, cell / "final.pt")
    t0 = time.perf_counter()
    pred = predict_split(ckpt, ctx.root, "training", cell / "pred", sequences=ctx.heldout, device=ctx.device)
    t_pred = time.perf_counter() - t0
    from distill.kitti import list_samples

    gt0 = list_samples(ctx.root, "training", ctx.heldout)[0].gt
    gt_dir = Path(gt0["disp_occ_0"]).parent.parent
    obj_dir = Path(gt0["obj_map"]).parent if "obj_map" in gt0 else None
    t0 = time.perf_counter()
    ev = evaluate_dirs(gt_dir, cell / "pred", obj_dir, sequences=ctx.heldout)
    t_eval = time.perf_counter() - t0
    curve = read_curve(run_dir / CURVE)
    rec = {"key": key, "row": row.key, "label": row.label, "seed": seed, "scores": scores(ev),
           "val_during_training": result.get("val", {}), "curve": curve,
           "convergence": convergence(curve, [st.steps for st in plan.stages]), "images": len(ev.sequences),
           "plan": describe(plan), "checkpoint": str(ckpt), "checkpoint_sha256": sha256_file(ckpt),
           "seconds": {"train": t_train, "predict": t_pred, "eval": t_eval},
           "predict_ms_per_pair": 1000 * pred.seconds_per_sample, "eval_notes": list(ev.notes)}
    _atomic_json(done, rec)
    log(f"cell {row.label} seed {seed} done in {t_train:.0f} s: "
        + ", ".join(f"{k} {v:.2f}" for k, v in rec["scores"].items() if k in COLUMNS))
    return {**rec, "skipped": False}
