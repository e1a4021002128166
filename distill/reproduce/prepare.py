"""What the cells need, made once and skipped when present: synthetic trees, proxies, GT, the initial weights.

Every step is resumable on its own terms: a synthetic tree is complete when its SYNTH.json exists
(distill.synth); labels are resumed by their manifest (distill.generate); pre-training resumes from its
state.pt and is done when ``init.pt`` exists (written last, atomically).
"""

from __future__ import annotations

import time
from dataclasses import asdict
from pathlib import Path

from distill.labels.errors import ConfigError
from distill.reproduce.presets import Pretrain, ReproPreset


def ensure_tree(path: Path, cfg, log) -> dict:
    """Generate the synthetic KITTI tree ``cfg`` at ``path`` unless a complete one with that config is there."""
    from distill.synth import generate_tree, read_meta

    meta = read_meta(path) if path.exists() else None
    if meta is not None:
        if meta["config"] != asdict(cfg):
            raise ConfigError(f"{path}: holds a synthetic tree with another config; choose another --out")
        return {"path": str(path), "generated": False, "seconds": 0.0, "config": meta["config"]}
    log(f"synthesising {cfg.sequences} sequences of {cfg.width}x{cfg.height} into {path}")
    t0 = time.perf_counter()
    generate_tree(path, cfg, progress=lambda i, n: log(f"  synth {i}/{n}") if i % 20 == 0 or i == n else None)
    return {"path": str(path), "generated": True, "seconds": time.perf_counter() - t0, "config": asdict(cfg)}


def ensure_labels(root: Path, out: Path, split: str, teacher: str, sequences, preset: ReproPreset,
                  teacher_kwargs: dict, device: str, log) -> dict:
    """Run `distill generate` (a no-op when the manifest already holds every sample); returns its summary.

    A FileSource (the GT import) runs in this process: reading PNGs takes less than starting dask workers.
    """
    from distill.generate import GenerateConfig, generate
    from distill.teachers.base import reads_files
    from distill.teachers.registry import teacher_class

    workers = 0 if reads_files(teacher_class(teacher)) else preset.gen_workers
    cfg = GenerateConfig(root=root, split=split, teacher=teacher, out=out, sequences=tuple(sequences),
                         workers=workers, device=device, teacher_kwargs=dict(teacher_kwargs))
    t0 = time.perf_counter()
    res = generate(cfg, quiet=True)
    dt = time.perf_counter() - t0
    if res.failed:
        raise ConfigError(f"{out}: {res.failed} samples failed to label ({'; '.join(res.errors[:3])}); "
                          "re-run to retry them")
    log(f"labels {out} ({split}, {teacher}): {res.plan['samples']} samples, {res.done} new, {dt:.0f} s")
    return {"path": str(out), "split": split, "teacher": teacher, "teacher_kwargs": dict(teacher_kwargs),
            "samples": res.plan["samples"], "labelled_now": res.done, "seconds": dt,
            "teacher_version": res.plan["teacher_version"], "config_hash": res.plan["config_hash"],
            "run_key": res.plan["run_key"], "weights_sha256": res.plan["weights_sha256"]}


def pretrain(tree: Path, out: Path, variant: str, cfg: Pretrain, device: str, workers: int, log,
             heldout: tuple[int, ...] = (), val_every: int = 0) -> dict:
    """Pre-train ``variant`` on every multiview pair of ``tree`` (dense GT) with the FT3D loss form.

    ``heldout`` sequences of ``tree`` are left out of training; every 4th of their multiview pairs is
    validated every ``val_every`` steps and at the end, into ``out/val.jsonl`` (distill.training.curves).
    Returns provenance; the weights are ``out/init.pt``, and ``out/info.json`` keeps the provenance of the run
    that trained them, so a later call on a finished folder returns the same record. Deterministic for seed 0.
    """
    import json

    import torch

    from distill.kitti import list_samples
    from distill.student import build_student
    from distill.student.checkpoint import save_checkpoint
    from distill.training.augment import Augment
    from distill.training.data import TrainDataset, TreeGTPairs
    from distill.training.loop import STATE, Hooks, LoopConfig, train
    from distill.training.lr import halvings
    from distill.training.stages import Selection, Stage, ft3d_lr

    final = out / "init.pt"
    info = {"path": str(final), "tree": str(tree), "variant": variant, "steps": cfg.steps, "lr0": cfg.lr0,
            "batch": cfg.batch, "crop": list(cfg.crop), "loss": "ft3d", "ema": cfg.ema,
            **({"match_steps": cfg.match_steps, "match_batch": cfg.match_batch, "match_crop": list(cfg.match_crop)}
               if cfg.match_steps else {}),
            "synth": asdict(cfg.synth), **({"model": dict(cfg.model)} if cfg.model else {})}
    if final.exists():
        done = out / "info.json"
        return {**(json.loads(done.read_text()) if done.is_file() else info), "trained_now": False}
    from distill.training.curves import CURVE, append_curve, convergence, read_curve
    from distill.training.validate import ValSample, evaluate_model

    if cfg.steps + cfg.match_steps < 1:
        raise ConfigError("a pre-training needs steps or match_steps")
    dense = [s for s in list_samples(tree, "multiview") if "disp_occ_0" in s.gt]
    samples = [s for s in dense if s.seq not in heldout]
    vals = [ValSample(s.sample_id, {"l1": s.l1, "r1": s.r1, "l2": s.l2, "r2": s.r2}, dict(s.gt))
            for s in dense if s.seq in heldout][::4]
    if not samples:
        raise ConfigError(f"{tree}: no multiview pair with dense GT to pre-train on")
    stages, sources = [], []
    if cfg.match_steps:  # first: pure translations of the training sequences' left images (training.translations)
        from distill.training.translations import TranslationSource

        frames = sorted({p for s in samples for p in (s.l1, s.l2)})
        stages.append(Stage("match", Selection("gt", "multiview"), cfg.match_steps, cfg.match_batch,
                            halvings(cfg.lr0, ()), loss="ft3d",
                            augment=Augment(pad_to=cfg.match_crop, crop=cfg.match_crop, color_p=0.0, zoom_p=0.0)))
        sources.append(TranslationSource(frames))
    if cfg.steps:
        stages.append(Stage("pretrain", Selection("gt", "multiview"), cfg.steps, cfg.batch, ft3d_lr(cfg.lr0, cfg.steps),
                            loss="ft3d", augment=Augment(pad_to=cfg.crop, crop=cfg.crop, color_p=cfg.color_p,
                                                         zoom_p=cfg.zoom_p), ema=cfg.ema))
        sources.append(TreeGTPairs([(s.sample_id, {"l1": s.l1, "r1": s.r1, "l2": s.l2, "r2": s.r2}, dict(s.gt))
                                      for s in samples]))
    stage = stages[-1]  # the validated one: the tree stage, or the translations alone (steps 0)
    torch.manual_seed(0)
    model = build_student(variant, **cfg.model)
    log(f"pre-training {variant} on {len(samples)} dense-GT pairs of {tree}: "
        + " then ".join(f"{st.steps} steps on " + ("translations" if st.name == "match" else "the tree")
                        for st in stages))
    t0 = time.perf_counter()

    def on_step(si, step, logs):
        log(f"  {stages[si].name} step {step}/{stages[si].steps} loss {logs['loss']:.4g}")

    cache: dict = {}

    def validate(model_, si, step):
        if stages[si] is not stage:  # the curve (and its convergence) is the last stage's
            return {}
        rates = evaluate_model(model_, vals, device, cache)
        append_curve(out / CURVE, {"stage": si, "stage_name": stage.name, "step": step, "global_step": step,
                                   **{k: round(v, 4) for k, v in rates.items()}})
        log(f"  pretrain validation step {step}: " + ", ".join(f"{k} {v:.2f} %" for k, v in rates.items()
                                                               if k.endswith("-all")))
        return rates

    train(model, tuple(stages), lambda si, st: TrainDataset(sources[si], st.augment, 0, si), out,
          LoopConfig(seed=0, workers=workers, ckpt_every=100, log_every=max(1, stage.steps // 10),
                     val_every=val_every if vals else 0),
          Hooks(on_step=on_step, validate=validate if vals else None), resume=(out / STATE).exists(), device=device)
    dt = time.perf_counter() - t0
    info = {**info, "samples": len(samples), "seconds": dt, "trained_now": True, "heldout": list(heldout)}
    if vals:
        info["validation"] = {"pairs": len(vals), "last": read_curve(out / CURVE)[-1],
                              "convergence": convergence(read_curve(out / CURVE), stage.steps),
                              "views": held_out_views(model, vals, cache)}
    from distill.labels.atomic import write_text_atomic

    write_text_atomic(out / "info.json", json.dumps(info, indent=1))  # before init.pt: a finished run has both
    save_checkpoint(final, model, provenance={"reproduce": "pretrain", **{k: str(v) for k, v in info.items()}})
    return info


def held_out_views(model, vals, cache: dict, pairs: int = 8) -> dict:
    """distill.student.views' probes on the first ``pairs`` validation pairs (0: the views matched, 1: ignored)."""
    from distill.student.views import view_reliance
    from distill.training.validate import load_val

    images = [(cache[v.sample_id] if v.sample_id in cache else load_val(v))[0] for v in vals[:pairs]]
    return {k: round(x, 4) for k, x in view_reliance(model, images).items()}


def pretrain_student(recipe, out: Path, device: str, log) -> dict:
    """Rebuild a shipped pre-trained student (presets.StudentRecipe) in ``out``; resumable like pretrain().

    Writes ``out/<name>.pt``: the final weights alone, in float16 (half the bytes; the held-out figures below are
    measured on this very file), and ``out/<name>.json``: recipe, sha256, held-out rates and the learning curve.
    """
    import copy
    import json

    import torch

    from distill.kitti import list_samples
    from distill.labels.atomic import write_text_atomic
    from distill.labels.shard import sha256_file
    from distill.student.checkpoint import load_checkpoint, save_checkpoint
    from distill.training.curves import CURVE, read_curve
    from distill.training.validate import ValSample, evaluate_model

    torch.set_num_threads(recipe.threads)
    tree = out / "tree"
    tree_info = ensure_tree(tree, recipe.pretrain.synth, log)
    info = pretrain(tree, out / "pretrain", recipe.variant, recipe.pretrain, device, 1, log,
                    heldout=recipe.heldout, val_every=recipe.val_every)
    model, _ = load_checkpoint(out / "pretrain" / "init.pt", variant=recipe.variant)
    dest = out / f"{recipe.name}.pt"
    save_checkpoint(dest, copy.deepcopy(model).half(), provenance={
        "recipe": recipe.name, "command": f"distill reproduce pretrain --student {recipe.name} --out OUT",
        "tree_seed": recipe.pretrain.synth.seed, "steps": recipe.pretrain.steps, "dtype": "float16"})
    shipped, _ = load_checkpoint(dest, variant=recipe.variant)
    vals = [ValSample(s.sample_id, {"l1": s.l1, "r1": s.r1, "l2": s.l2, "r2": s.r2}, dict(s.gt))
            for s in list_samples(tree, "multiview", recipe.heldout)]
    rates = evaluate_model(shipped, vals, device)
    record = {"name": recipe.name, "file": dest.name, "sha256": sha256_file(dest),
              "bytes": dest.stat().st_size, "command": f"distill reproduce pretrain --student {recipe.name} --out OUT",
              "heldout": {"sequences": list(recipe.heldout), "pairs": len(vals),
                          **{k: round(v, 3) for k, v in rates.items()}},
              # without the folders it ran in (paths of this machine); "tree" below is the tree's config
              "pretrain": {k: v for k, v in info.items() if k not in ("path", "tree", "trained_now")},
              "tree": tree_info["config"],
              "curve": read_curve(out / "pretrain" / CURVE)}
    write_text_atomic(out / f"{recipe.name}.json", json.dumps(record, indent=1))
    log(f"{dest}: sha256 {record['sha256']}, held-out ({len(vals)} pairs) "
        + ", ".join(f"{k} {v:.2f} %" for k, v in rates.items() if k.endswith("-all")))
    return record
