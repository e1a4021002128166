"""Execute a training Plan: model, datasets, DDP set-up, TensorBoard, validation (RUN/val.jsonl, RUN/curves.png),
per-stage exports, RUN/config.toml."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import torch

from distill.labels.errors import ConfigError, DataError
from distill.labels.memory import keep_freed_memory
from distill.training.config_file import resolved_config, write_config
from distill.training.curve_png import refresh_curves_png
from distill.training.curves import CURVE, append_curve, read_curve
from distill.training.data import StoreSource, TrainDataset
from distill.training.loop import STATE, Hooks, finished_stages, read_state, train
from distill.training.plan import Plan
from distill.training.trained_scale import stage_scale
from distill.training.validate import ValSample, evaluate_model


def _init_distributed(device: str) -> tuple[str, int]:
    """Under torchrun (WORLD_SIZE > 1): join the process group; returns (device, rank)."""
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1:
        return device, 0
    import torch.distributed as dist

    local = int(os.environ.get("LOCAL_RANK", "0"))
    cuda = device.startswith("cuda") and torch.cuda.is_available()
    if not dist.is_initialized():
        dist.init_process_group("nccl" if cuda else "gloo")
    if cuda:
        torch.cuda.set_device(local)
        device = f"cuda:{local}"
    return device, dist.get_rank()


# What gloo says when the other end of a collective has gone (its process died, its node is lost); other backends'
# errors pass through as they are
PEER_LOST = ("Connection closed by peer", "Connection reset by peer", "Broken pipe")


def lost_peer(e: BaseException) -> str | None:
    """Which PEER_LOST words a collective's error ``e`` holds (DDP run only), or None for any other error."""
    if int(os.environ.get("WORLD_SIZE", "1")) <= 1:
        return None
    text = str(e)
    return next((w for w in PEER_LOST if w in text), None)


def build_model(plan: Plan):
    """A fresh network of the variant, or with --init the stored one: its own config (an older checkpoint of a
    variant whose definition changed since, e.g. DwarfConfig.cosine, keeps the network it was trained as)."""
    if plan.request.init is not None:
        from distill.student.checkpoint import load_checkpoint

        model, _ = load_checkpoint(plan.request.init, variant=plan.request.variant)
        return model.train()
    from distill.student import build_student

    return build_student(plan.request.variant)


def _datasets(plan: Plan):
    req = plan.request
    if req.schedule == "ft3d":
        from distill.training.ft3d import FT3DSource

        src = FT3DSource(req.ft3d, "train")
        return lambda si, stage: TrainDataset(src, stage.augment, req.seed, si)

    def make(si, stage):
        src = StoreSource(plan.stores, plan.items[si], req.root, req.images, valid_with=stage.selection.valid_with,
                          transform=plan.label_transform, confidence=stage.selection.weight == "confidence")
        return TrainDataset(src, stage.augment, req.seed, si)

    return make


def check_run_dir(plan: Plan) -> None:
    """A run folder holding a run is refused without --resume, and with --resume when the [run] or [train]
    configuration its state.pt records differs from the plan's (the [loop] settings may change: a drill stops with
    stop_at, then resumes)."""
    out = Path(plan.request.out)
    if (out / STATE).exists() and not plan.request.resume:
        raise ConfigError(f"{out}: holds a run already (state.pt); pass --resume or choose another --out")
    if plan.request.resume and (out / STATE).exists():
        stored, ours = read_state(out / STATE)["provenance"].get("config", {}), resolved_config(plan)
        keys = ("run", "train")
        differ = config_differences({k: stored.get(k) for k in keys}, {k: ours[k] for k in keys})
        if differ:
            raise ConfigError(f"{out / STATE}: the run was started with a different configuration; refusing to resume "
                              f"({'; '.join(differ)})")


def config_differences(stored: object, ours: object, path: tuple = ()) -> list[str]:
    """``[section] key: started with A, now B`` for every key whose value differs between two resolved
    configurations (nested tables walked; a key only one side has shows ``unset`` on the other)."""
    if isinstance(stored, dict) and isinstance(ours, dict):
        out = []
        for k in sorted(set(stored) | set(ours), key=str):
            out += config_differences(stored.get(k, _UNSET), ours.get(k, _UNSET), (*path, k))
        return out
    if stored == ours:
        return []
    name = f"[{path[0]}] {'.'.join(map(str, path[1:]))}".strip() if path else "configuration"
    return [f"{name}: started with {_shown(stored)}, now {_shown(ours)}"]


_UNSET = object()


def _shown(value: object) -> str:
    return "unset" if value is _UNSET or value is None else repr(value)


def val_samples(plan: Plan) -> list[ValSample]:
    if not plan.val_sequences or plan.request.root is None:
        return []
    from distill.kitti import list_samples

    return [ValSample(s.sample_id, {"l1": s.l1, "r1": s.r1, "l2": s.l2, "r2": s.r2}, dict(s.gt))
            for s in list_samples(plan.request.root, "training", plan.val_sequences)]


def _export(out: Path, model, stage_index: int, stage, plan: Plan) -> Path:
    """``stage<i>_<name>.pt`` (distill.student.checkpoint) and the same weights as ``.safetensors`` + ``.json``."""
    from distill.student.checkpoint import save_checkpoint, save_safetensors

    path = out / f"stage{stage_index}_{stage.name}.pt"
    prov = {"schedule": plan.request.schedule, "preset": plan.request.preset, "stage": stage.name,
            "steps": stage.steps, "variant": plan.request.variant, "seed": plan.request.seed,
            "config": resolved_config(plan), "scale": stage_scale(plan, stage_index)}
    save_safetensors(path.with_suffix(".safetensors"), model, provenance=prov)
    save_checkpoint(path, model, provenance=prov)  # last: the .pt marks the stage's export as complete
    return path


def _panels(writer, step: int, batch: dict, preds: list) -> None:
    try:
        from distill.viz.colors import disp_to_color, flow_to_color
    except ImportError:  # visualisation is optional
        return
    from distill.student import from_model_units

    out = from_model_units(preds[0][:1].float().cpu(), tuple(batch["l1"].shape[-2:]))
    gt_flow = batch["flow"][0].permute(1, 2, 0).cpu().numpy()
    pr_flow = out["flow"][0].permute(1, 2, 0).numpy()
    fmax = float(max(abs(gt_flow).max(), 1.0))
    writer.add_image("flow/gt", flow_to_color(gt_flow, max_flow=fmax), step, dataformats="HWC")
    writer.add_image("flow/pred", flow_to_color(pr_flow, max_flow=fmax), step, dataformats="HWC")
    d_gt, v = batch["d1"][0, 0].cpu().numpy(), batch["valid_d1"][0, 0].cpu().numpy()
    dmax = float(max(d_gt.max(), 1.0))
    writer.add_image("d1/gt", disp_to_color(d_gt, v, max_disp=dmax), step, dataformats="HWC")
    writer.add_image("d1/pred", disp_to_color(out["d1"][0, 0].numpy(), None, max_disp=dmax), step, dataformats="HWC")


def _summary_writer(path: Path, log):
    """TensorBoard's SummaryWriter, or None (with one line saying so) when tensorboard is not installed."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:
        log("tensorboard is not installed: no tb/ scalars (validation is still written to val.jsonl); "
            "pip install tensorboard to get them")
        return None
    return SummaryWriter(str(path))


def run(plan: Plan, log=None, on_progress=None) -> dict:
    """Train the plan; ``log(str)`` receives progress lines (stderr in the CLI), ``on_progress(done, total)`` the
    global step at each logged step (a progress bar's). Returns the trainer's result."""
    log = log or (lambda s: print(s, file=sys.stderr))
    # a training process allocates the same batch and activation tensors every step: keep their pages mapped
    # (on CPU the batch's float images alone are ~3,400 page faults per sample otherwise; benchmarks/bench_loader)
    keep_freed_memory()
    device, rank = _init_distributed(plan.request.device)
    out = Path(plan.request.out)
    if rank == 0:
        check_run_dir(plan)
    if plan.request.resume and finished_stages(out) >= len(plan.stages):
        log(f"{out}: the run has already finished all {len(plan.stages)} stages; nothing to do")
        return {"stage": len(plan.stages), "step": 0, "finished": True, "val": {}}
    torch.manual_seed(plan.request.seed)
    model = build_model(plan)  # before config.toml: a wrong --init is refused without touching --out
    if rank == 0:
        write_config(plan)
    writer = _summary_writer(out / "tb", log) if rank == 0 else None
    vals, cache = val_samples(plan), {}
    offsets = [sum(s.steps for s in plan.stages[:i]) for i in range(len(plan.stages))]
    total_steps = sum(s.steps for s in plan.stages)

    def on_step(si, step, logs):
        g = offsets[si] + step
        if writer is not None:
            for k, v in logs.items():
                writer.add_scalar(f"train/{k}", v, g)
        log(f"stage {si} {plan.stages[si].name} step {step}/{plan.stages[si].steps} "
            f"loss {logs['loss']:.4g} lr {logs['lr']:.3g}")
        if on_progress is not None:
            on_progress(g, total_steps)

    def validate(model_, si, step):
        if not vals:
            return {}
        rates = evaluate_model(model_, vals, device, cache)
        g = offsets[si] + step
        append_curve(out / CURVE, {"stage": si, "stage_name": plan.stages[si].name if si < len(plan.stages) else "",
                                   "step": step, "global_step": g, **{k: round(v, 4) for k, v in rates.items()}})
        refresh_curves_png(out, plan.request.schedule, [s.name for s in plan.stages], [s.steps for s in plan.stages],
                           log)
        if writer is not None:
            for k, v in rates.items():
                writer.add_scalar(f"val/{k}", v, g)
        log(f"validation ({len(vals)} pairs) stage {si} step {step}: "
            + ", ".join(f"{k} {v:.2f} %" for k, v in rates.items()))
        return rates

    def stage_end(model_, si, stage):
        path = _export(out, model_, si, stage, plan)
        log(f"stage {si} {stage.name} done: weights {path}")

    hooks = Hooks(on_step=on_step, validate=validate, on_stage_end=stage_end,
                  on_batch=(lambda si, g, b, p: _panels(writer, g, b, p)) if writer is not None else None)
    log(plan.val_note)
    log(plan.precision_note)
    for line in plan.skip_notes:
        log(line)
    if rank == 0 and vals and not any(r["global_step"] == 0 for r in read_curve(out / CURVE)):
        validate(model.to(device), 0, 0)  # the curve's first point: the initial weights
    try:
        result = train(model, plan.stages, _datasets(plan), out, plan.loop, hooks, plan.request.resume, device,
                       provenance={"config": resolved_config(plan)})
    except RuntimeError as e:
        why = lost_peer(e)
        if why is None:
            raise
        raise DataError(out, f"rank {rank} lost a peer mid-run ({why}): a node or one of its ranks died; start "
                             f"every node again with --resume (the run goes on from {STATE}, written every "
                             f"{plan.loop.ckpt_every} steps)") from e
    if writer is not None:
        writer.close()
    return result
