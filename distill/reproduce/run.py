"""`distill reproduce table2` as a plain function: prepare what is missing, run every cell, write the outputs.

OUT/ holds: kitti/ (the synthetic KITTI stand-in when --root is omitted), pretrain_tree/ + pretrain/
(the FlyingThings3D stand-in and the shared initial weights), labels/proxies, labels/gt, cells/<row>/seed<k>/,
and the results: results.json, table.md, table2.png, curves.png.
"""

from __future__ import annotations

import json
import os
import sys
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from distill.labels.atomic import write_text_atomic
from distill.labels.errors import ConfigError
from distill.reproduce.cells import COLUMNS, ROWS, CellContext, cell_precisions, run_cell
from distill.reproduce.chart import curves_title, table_title, write_chart, write_curves
from distill.reproduce.lock import run_when_free
from distill.reproduce.presets import ReproPreset, resolve_preset
from distill.reproduce.table import PAPER_TABLE2, aggregate, compare, markdown, ranking
from distill.teachers.opencv_raw import MASK_PREFIX


@dataclass(frozen=True)
class Table2Request:
    preset: str | ReproPreset  # a shipped recipe's name, a recipe file, or the recipe itself
    out: Path
    root: Path | None = None
    teacher: str | None = None  # default: the preset's
    teacher_weights: Path | None = None
    seeds: int | None = None  # default: the preset's
    init: Path | None = None  # default: pre-train (smoke, cpu); required for paper
    device: str = "cpu"


def _machine() -> dict:
    """distill.machine's record (CPU model and features included) and the load when the results were written."""
    from distill.machine import machine

    return {**machine(), "loadavg_at_end": list(os.getloadavg()) if hasattr(os, "getloadavg") else None}


def _splits(root: Path, heldout: tuple[int, ...] | None) -> tuple[tuple[int, ...], tuple[int, ...], str]:
    from distill.kitti import list_samples
    from distill.training.plan import split_sequences

    seqs = sorted({s.seq for s in list_samples(root, "training", usable_only=False)})
    train, val, note = split_sequences(seqs, "ablation")
    if heldout is not None:
        missing = sorted(set(heldout) - set(seqs))
        if missing:
            raise ConfigError(f"{root}: held-out sequences {missing} are not in the training split")
        val, note = tuple(heldout), f"held-out sequences {list(heldout)} (the preset's)"
        train = tuple(s for s in seqs if s not in val)
    return train, val, note


def _has_masks(labels: Path) -> bool:
    """Whether the masked row can train: the first multiview row has extras training masks with (and_extras)."""
    from distill.labels.store import LabelStore
    from distill.training.data import masked_components

    store = LabelStore(labels)
    ids = store.ids(split="multiview")
    return bool(ids) and bool(masked_components(store.read(ids[0]), MASK_PREFIX))


def conclusions(rows: list[dict], quality: list[dict] = ()) -> dict:
    """The paper's claims checked on our means, whether the consistency masks helped Px→Gt, and how far the Px
    student is from its proxies (``quality``: proxy_quality's rows; the first is the unmasked label set)."""
    by = {r["label"]: r["stats"] for r in rows}
    mean = lambda lab, c: by[lab][c]["mean"]  # noqa: E731
    out = {}
    if "Px" in by and quality:
        # the student on the held-out pairs against its labels on the training pairs they cover
        ratio = {c: mean("Px", c) / quality[0]["scores"][c] for c in ("F1-All", "D1-All")
                 if quality[0]["scores"].get(c)}
        out["px_over_proxies"] = {c: round(v, 3) for c, v in ratio.items()}
        out["px_within_1_5x_of_proxies"] = bool(ratio) and all(v <= 1.5 for v in ratio.values())
    if all(k in by for k in PAPER_TABLE2):
        out["px_then_gt_best_on"] = {c: all(mean("Px→Gt", c) <= mean(k, c) for k in PAPER_TABLE2)
                                     for c in ("F1-All", "D2-All", "SF-All")}
        # whether the difference the paper reports (Px→Gt below Gt) stands out of the seeds' spread
        out["px_then_gt_vs_gt"] = compare(rows, "Px→Gt", "Gt")
        out["proxy_rows_beat_gt_on_D1"] = {k: mean(k, "D1-All") < mean("Gt", "D1-All")
                                           for k in ("Px", "Px+Gt", "Px→Gt")}
    if "Px→Gt" in by and "Px→Gt, masked" in by:
        f = {}
        for c in COLUMNS:
            a, b = by["Px→Gt"][c], by["Px→Gt, masked"][c]
            f[c] = {"delta_masked_minus_plain": b["mean"] - a["mean"], "spread_sum": a["std"] + b["std"],
                    "helps": b["mean"] < a["mean"], "beyond_spread": abs(b["mean"] - a["mean"]) > a["std"] + b["std"]}
        out["filtering"] = f
    return out


def convergence_summary(cells: list[dict]) -> dict:
    """Per cell whether its learning curve converged (distill.training.curves), and whether every cell did."""
    per = {f"{c['row']}/seed{c['seed']}": c.get("convergence", {}).get("converged") for c in cells}
    return {"converged": per, "all_converged": bool(per) and all(v is True for v in per.values())}


@dataclass(frozen=True)
class Prepared:
    """What every cell of an experiment shares, and where it came from."""

    ctx: CellContext
    provenance: dict
    teacher: str
    split_note: str


def prepare(req: Table2Request, preset, log) -> Prepared:
    """Synthesise, label and pre-train what is missing in ``req.out`` (each step skipped when present).

    One process prepares at a time: a second `reproduce` on the same OUT waits for the first, then finds every
    step done."""
    from distill.reproduce.lock import held_when_free

    out = Path(req.out)
    out.mkdir(parents=True, exist_ok=True)
    with held_when_free(out, log, f"prepare {out} (labels, initial weights)"):
        return _prepare(req, preset, out, log)


def _prepare(req: Table2Request, preset, out: Path, log) -> Prepared:
    from distill.reproduce.prepare import ensure_labels, ensure_tree, pretrain

    prov: dict = {"preset": preset.name}
    if req.root is None:
        if preset.synth is None:
            raise ConfigError(f"preset {preset.name} needs --root KITTI (the real dataset)")
        prov["tree"] = ensure_tree(out / "kitti", preset.synth, log)
        root = out / "kitti"
    else:
        root = Path(req.root)
    train_seqs, heldout, note = _splits(root, preset.heldout)
    log(f"training sequences {len(train_seqs)}, {note}")
    teacher = req.teacher or preset.teacher
    tkw = dict(preset.teacher_kwargs) if req.teacher is None else {}
    if req.teacher_weights is not None:
        tkw["weights"] = str(req.teacher_weights)
    labels, gt_labels = out / "labels" / "proxies", out / "labels" / "gt"
    prov["proxies"] = ensure_labels(root, labels, "multiview", teacher, train_seqs, preset, tkw, req.device, log)
    prov["gt"] = ensure_labels(root, gt_labels, "training", "gt", train_seqs, preset, {}, req.device, log)
    if req.init is not None:
        init, prov["init"] = Path(req.init), {"path": str(req.init), "given": True}
    elif preset.shipped_init is not None:
        init, prov["init"] = shipped_student(preset.shipped_init)
    elif preset.pretrain is not None:
        tree = ensure_tree(out / "pretrain_tree", preset.pretrain.synth, log)
        prov["init"] = {**pretrain(out / "pretrain_tree", out / "pretrain", preset.variant, preset.pretrain,
                                   req.device, preset.loader_workers, log), "tree_info": tree}
        init = out / "pretrain" / "init.pt"
    else:
        raise ConfigError(f"preset {preset.name} needs --init CKPT (a FlyingThings3D run: "
                          "distill train --schedule ft3d ...)")
    ctx = CellContext(out=out, root=root, labels=labels, gt_labels=gt_labels, init=init, variant=preset.variant,
                      train_preset=preset.train_preset, knobs=preset.train, train_sequences=train_seqs,
                      heldout=heldout, device=req.device, loader_workers=preset.loader_workers,
                      labels_key=f"{prov['proxies']['run_key']}+{prov['gt']['run_key']}")
    return Prepared(ctx, prov, teacher, note)


def shipped_student(name: str) -> tuple[Path, dict]:
    """The path of a pre-trained student shipped in distill/student/pretrained/, checked against its recorded sha256."""
    from distill.student.pretrained import pretrained_path

    path, record = pretrained_path(name)
    return path, {"path": str(path), "shipped": name, "sha256": record["sha256"], "command": record["command"],
                  "heldout": record["heldout"]}


TABLE2_RECIPE = "table2_recipe.toml"  # the resolved recipe of the table in OUT, beside its results.json


def write_recipe(path: Path, preset: ReproPreset) -> None:
    """The resolved recipe as TOML (atomically): ``--preset`` of this file runs the same cells."""
    from distill import tomlconf

    path.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(path, tomlconf.dumps(preset))


def reproduce_table2(req: Table2Request, log=None, on_progress=None) -> dict:
    """Run (or resume) the whole table; returns the results dict also written to OUT/results.json.
    ``on_progress(done, total)`` is called after each finished cell."""
    from distill.reproduce.quality import shared_proxy_quality

    log = log or (lambda s: print(s, file=sys.stderr))
    preset = resolve_preset(req.preset)
    out = Path(req.out)
    t_start = time.perf_counter()
    prep = prepare(req, preset, log)
    write_recipe(out / TABLE2_RECIPE, preset)
    ctx, prov, teacher, note = prep.ctx, prep.provenance, prep.teacher, prep.split_note
    root, labels, train_seqs, heldout = ctx.root, ctx.labels, ctx.train_sequences, ctx.heldout
    masks = _has_masks(labels)
    seeds = req.seeds or preset.seeds
    tasks, notes = [], []
    for row in ROWS:
        if row.valid_with and not masks:
            notes.append(f"row {row.label} skipped: the {teacher} proxies carry no '{MASK_PREFIX}_*' masks")
            continue
        tasks += [partial(run_cell, ctx, row, seed, log) for seed in range(seeds)]
    cells = run_when_free(tasks, log, on_done=on_progress)
    if len(precisions := cell_precisions(cells)) > 1:
        notes.append(f"cells trained at different precisions ({', '.join(precisions)}), on different kinds of "
                     "machine: each cell's plan says which")
    t0 = time.perf_counter()
    quality = shared_proxy_quality(out, labels, masks, ctx.labels_key, log)
    t_quality = time.perf_counter() - t0
    rows = aggregate(cells)
    header = table_title(preset.name, preset.variant, seeds, len(heldout), teacher)
    results = {
        "preset": preset.name, "variant": preset.variant, "seeds": list(range(seeds)), "root": str(root),
        "train_sequences": list(train_seqs), "heldout": list(heldout), "split_note": note, "teacher": teacher,
        "paper": PAPER_TABLE2, "rows": rows, "ranking": ranking(rows), "conclusions": conclusions(rows, quality),
        "label_quality": quality, "cells": cells, "provenance": prov, "notes": notes,
        "seconds": {"total_this_invocation": time.perf_counter() - t_start, "quality": t_quality,
                    "cells_train": sum(c["seconds"]["train"] for c in cells)},
        "cells_skipped": sum(1 for c in cells if c["skipped"]), "machine": _machine(), "preset_cost": preset.cost,
        "precisions": precisions,
        **convergence_summary(cells),
    }
    write_text_atomic(out / "results.json", json.dumps(results, indent=1, ensure_ascii=False))
    md = markdown(rows, quality, f"**{header}**")
    write_text_atomic(out / "table.md", md)
    write_chart(out / "table2.png", rows, header)
    write_curves(out / "curves.png", cells, curves_title(preset.name, seeds, len(heldout)))
    results["markdown"] = md
    return results
