"""One explicit training loop over a schedule's stages, with exact resume and optional DDP.

Full state goes to ``RUN/state.pt`` every ``ckpt_every`` steps, at the end of every stage and when ``stop_at`` is
reached: a distill.student.checkpoint file (atomic, read with weights_only) whose ``optimizer`` holds Adam's state and
whose ``trainer_state`` holds the loop's position: ``stage``, ``step``, ``torch_rng``, ``cuda_rng`` and ``done``
(the names of the finished stages); its ``provenance`` is what the caller passes (distill.training.run: the
run's configuration, so a resume needs nothing beside state.pt). Because the
data order and the augmentation are functions of (seed, stage, step) (distill.training.data), a resumed
run replays exactly the batches of an uninterrupted one: same weights, bit for bit, on CPU.
Each stage starts a fresh Adam (the official second stage is a new run restoring the weights).

A stage with ``ema`` > 0 keeps a moving average of the weights (torch.optim.swa_utils.AveragedModel, seeded
with the stage's starting weights, updated after every step, its decay ramped up from the stage's start when
``ema_warmup`` is set; its state is in ``trainer_state["ema"]``):
validation sees the average, and at the stage's end the model takes it, so the export, state.pt and the next
stage start from the averaged weights.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import torch
import torch.distributed as dist
from torch.optim.swa_utils import AveragedModel

from distill.checks import MAX_SEED, check_fields, ranged
from distill.labels.errors import DataError
from distill.labels.faults import fault_point
from distill.student.checkpoint import read_checkpoint, save_checkpoint
from distill.training.data import StepSampler, TrainDataset, batches, images_to_float
from distill.training.losses import LossConfig, masks4, targets, total_loss, weights4
from distill.training.lr import lr_at
from distill.training.stages import MAX_STEPS, Stage

STATE = "state.pt"


@dataclass(frozen=True)
class LoopConfig:
    """The loop's knobs (section [loop] of a train config); each number's range is its field's."""

    seed: int = ranged(0, 0, MAX_SEED)
    workers: int = ranged(2, 0, 256)
    ckpt_every: int = ranged(500, 0, MAX_STEPS)
    # steps between validations inside a stage (0: only at each stage's end); make_plan sets it to a tenth of the
    # run unless the config says otherwise, so every run has a learning curve
    val_every: int = ranged(0, 0, MAX_STEPS)
    # validations inside each stage, spread over its own steps (0: val_every): a short stage after a long one
    # (Px→Gt's GT stage) still gets a curve dense enough for distill.training.curves to read its tail
    stage_val_points: int = ranged(0, 0, 100_000)
    log_every: int = ranged(10, 1, MAX_STEPS)
    # global step (over all stages) at which to checkpoint and return (tests, kill drills)
    stop_at: int | None = ranged(None, 0, MAX_STEPS)
    # the forward's arithmetic: "fp32", or "bf16" autocast (weights, Adam and the loss stay fp32); make_plan
    # resolves "auto" per machine (distill.machine.train_precision). Like the rest of [loop], a resume may change it.
    precision: str = "fp32"

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass
class Hooks:
    """Callbacks the caller (distill.training.run, distill.reproduce.prepare) provides; all optional, rank 0 only."""

    on_step: Callable[[int, int, dict], None] | None = None  # (stage index, step, logs)
    validate: Callable[[torch.nn.Module, int, int], dict] | None = None  # (model, stage index, step) -> metrics
    on_stage_end: Callable[[torch.nn.Module, int, Stage], None] | None = None  # weights-only export
    on_batch: Callable[[int, int, dict, list], None] | None = None  # (stage, step, batch, preds): image panels


def rank_world() -> tuple[int, int]:
    if dist.is_available() and dist.is_initialized():
        return dist.get_rank(), dist.get_world_size()
    return 0, 1


def save_state(path: Path, model, optimizer, stage: int, step: int, provenance: Mapping,
               done: tuple[str, ...] = (), ema: AveragedModel | None = None) -> None:
    """Write the resume state (see the module docstring); ``optimizer`` None at a stage's end (fresh Adam next)."""
    position = {"stage": stage, "step": step, "torch_rng": torch.get_rng_state(),
                "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None, "done": list(done),
                "ema": ema.state_dict() if ema is not None else None}
    save_checkpoint(path, model, provenance=dict(provenance), optimizer=optimizer, trainer_state=position)


def read_state(path: Path) -> dict:
    """The checkpoint dict of a resume state; DataError naming the file for an export or a foreign / old file."""
    blob = read_checkpoint(path)
    if not isinstance(blob.get("trainer_state"), dict) or "stage" not in blob["trainer_state"]:
        raise DataError(path, "holds weights without a training position (an export, not a resume state)")
    return blob


def finished_stages(run_dir: Path) -> int:
    """How many stages the run in ``run_dir`` has completed (0 when it holds no state)."""
    path = Path(run_dir) / STATE
    if not path.exists():
        return 0
    return int(read_state(path)["trainer_state"]["stage"])


def ema_decay(ema: float, warmup: bool, n: int) -> float:
    """The average's decay at its ``n``-th update after the seeding copy (Stage.ema, Stage.ema_warmup)."""
    return min(ema, (1 + n) / (10 + n)) if warmup else ema


def _ema_update(ema: float, warmup: bool):
    """AveragedModel's multi_avg_fn: w̄ ← d·w̄ + (1 − d)·w with d = ema_decay(ema, warmup, n)."""

    @torch.no_grad()
    def update(averaged: list[torch.Tensor], current: list[torch.Tensor], n_averaged: torch.Tensor) -> None:
        torch._foreach_lerp_(averaged, current, 1.0 - ema_decay(ema, warmup, int(n_averaged)))

    return update


def _average(model: torch.nn.Module, stage: Stage, saved: Mapping | None) -> AveragedModel | None:
    """The stage's weight average: restored from ``saved`` (a resume), else seeded with the current weights."""
    if not stage.ema:
        return None
    ema = AveragedModel(model, multi_avg_fn=_ema_update(stage.ema, stage.ema_warmup))
    if saved is not None:
        ema.load_state_dict(saved)
    else:
        ema.update_parameters(model)  # the first update copies: the average starts at the stage's start
    return ema


def forward_loss(net, model: torch.nn.Module, b: dict, loss_cfg: LossConfig, precision: str = "fp32"
                 ) -> tuple[torch.Tensor, dict[str, float], list[torch.Tensor]]:
    """(loss, logged parts, predictions) of one batch ``b`` (float images l1, r1, l2, r2 B×3×H×W in [0, 1]; labels
    d1, d2 B×1×H×W and flow B×2×H×W in px, their valid_* masks, and conf_* B×1×H×W weights where the stage's
    proxy_weight is "confidence"). ``net``: ``model`` or its DDP wrapper. Under bf16
    only the forward runs in autocast; the pyramid comes back to fp32 before the loss, whose per-pixel sums would
    lose digits in bf16."""
    device_type = b["l1"].device.type
    with torch.autocast(device_type, dtype=torch.bfloat16, enabled=precision == "bf16"):
        preds = net(b["l1"], b["r1"], b["l2"], b["r2"])
    preds = [p.float() for p in preds]
    target = targets(b["d1"], b["d2"], b["flow"])
    mask = masks4(b["valid_d1"], b["valid_d2"], b["valid_flow"])
    if "conf_d1" in b:  # [train] proxy_weight = "confidence"
        mask = weights4(mask, b["conf_d1"], b["conf_d2"], b["conf_flow"])
    loss, logs = total_loss(model, preds, target, mask, loss_cfg)
    return loss, logs, preds


def make_optimizer(model: torch.nn.Module, lr: float) -> torch.optim.Adam:
    """Adam (0.9, 0.999, 1e-8), the official optimiser, over all parameters at once (``foreach``): the same
    numbers bit for bit as torch's per-tensor loop (so committed cells and shipped students retrain to their
    bytes), in a few multi-tensor ops instead of ~10 small ops for each of tiny's 246 tensors. The fused kernel
    is faster still but rounds differently (docs/speed.md)."""
    return torch.optim.Adam(model.parameters(), lr=lr, betas=(0.9, 0.999), eps=1e-8, foreach=True)


def train_step(net, model: torch.nn.Module, optim: torch.optim.Optimizer, b: dict, loss_cfg: LossConfig,
               precision: str = "fp32") -> tuple[torch.Tensor, dict[str, float], list[torch.Tensor]]:
    """One optimisation step on batch ``b`` (:func:`forward_loss`'s arguments): forward and loss, backward, Adam.
    Returns what :func:`forward_loss` returns; benchmarks/bench_train.py times exactly this."""
    loss, logs, preds = forward_loss(net, model, b, loss_cfg, precision)
    optim.zero_grad(set_to_none=True)
    loss.backward()
    optim.step()
    return loss, logs, preds


def _to(batch: dict, device) -> dict:
    return images_to_float({k: v.to(device, non_blocking=True) for k, v in batch.items()})  # uint8 images -> [0, 1]


def _loader(ds: TrainDataset, stage: Stage, seed: int, salt: int, start: int, workers: int) -> Iterator[dict]:
    rank, world = rank_world()
    sampler = StepSampler(len(ds), stage.batch, stage.steps, seed, salt, start, rank, world)
    return batches(ds, sampler, workers, pin_memory=torch.cuda.is_available())


def train(model: torch.nn.Module, stages: tuple[Stage, ...], datasets: Callable[[int, Stage], TrainDataset],
          run_dir: Path, cfg: LoopConfig = LoopConfig(), hooks: Hooks = Hooks(), resume: bool = False,
          device: str = "cpu", provenance: Mapping = MappingProxyType({})) -> dict:
    """Train every stage in order. Returns {"stage": i, "step": s, "finished": bool, "val": last metrics}.

    ``provenance``: plain values recorded in every RUN/state.pt (distill.student.checkpoint refuses anything else).
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    rank, world = rank_world()
    model.to(device)
    blob = read_state(run_dir / STATE) if resume and (run_dir / STATE).exists() else None
    state = blob["trainer_state"] if blob else None
    if world > 1:
        same_position(run_dir / STATE, (state["stage"], state["step"]) if state else None)
    start_stage = state["stage"] if state else 0
    if blob:
        model.load_state_dict(blob["model"])
    net = torch.nn.parallel.DistributedDataParallel(model) if world > 1 else model
    offset = sum(s.steps for s in stages[:start_stage])
    last_val: dict = {}
    for si in range(start_stage, len(stages)):
        stage = stages[si]
        val_every = max(1, stage.steps // cfg.stage_val_points) if cfg.stage_val_points else cfg.val_every
        loss_cfg = LossConfig(form=stage.loss)
        optim = make_optimizer(model, lr_at(stage.lr, 0))
        step, saved_ema = 0, None
        if state and state["stage"] == si:
            if blob["optimizer"] is not None:
                optim.load_state_dict(blob["optimizer"])
            torch.set_rng_state(state["torch_rng"])
            step, saved_ema = state["step"], state.get("ema")
            state = None
        ema = _average(model, stage, saved_ema)
        ds = datasets(si, stage)
        model.train()
        for batch in _loader(ds, stage, cfg.seed, si, step, cfg.workers):
            if cfg.stop_at is not None and offset + step >= cfg.stop_at:
                break
            lr = lr_at(stage.lr, step)
            for g in optim.param_groups:
                g["lr"] = lr
            b = _to(batch, device)
            loss, logs, preds = train_step(net, model, optim, b, loss_cfg, cfg.precision)
            if ema is not None:
                ema.update_parameters(model)
            step += 1
            logs.update(loss=float(loss.detach()), lr=lr)
            if rank == 0:
                if hooks.on_step and (step % cfg.log_every == 0 or step == stage.steps):
                    hooks.on_step(si, step, logs)
                if hooks.on_batch and (step % max(cfg.log_every * 10, 1) == 0 or step == stage.steps):
                    hooks.on_batch(si, offset + step, b, [p.detach() for p in preds])
                if cfg.ckpt_every and step % cfg.ckpt_every == 0 and step < stage.steps:
                    save_state(run_dir / STATE, model, optim, si, step, provenance, ema=ema)
                fault_point("train-step")
                if hooks.validate and val_every and step % val_every == 0 and step < stage.steps:
                    last_val = hooks.validate(ema.module if ema is not None else model, si, step)
                    model.train()
        if step < stage.steps:  # stopped early (stop_at): checkpoint where we are and return
            if rank == 0:
                save_state(run_dir / STATE, model, optim, si, step, provenance, ema=ema)
            _barrier()
            return {"stage": si, "step": step, "finished": False, "val": last_val}
        if ema is not None:  # the stage's result is its average
            model.load_state_dict(ema.module.state_dict())
        if rank == 0:
            if hooks.validate:
                last_val = hooks.validate(model, si, step)
            if hooks.on_stage_end:
                hooks.on_stage_end(model, si, stage)
            # the next stage starts at step 0 with fresh Adam; record that this one is done
            save_state(run_dir / STATE, model, None, si + 1, 0, provenance, tuple(s.name for s in stages[: si + 1]))
        _barrier()
        offset += stage.steps
    return {"stage": len(stages), "step": 0, "finished": True, "val": last_val}


def same_position(path: Path, position: tuple[int, int] | None) -> None:
    """Every rank of a DDP run must resume from the same (stage, step) (None: from the start). A rank that reads
    another position (its node sees another RUN folder, or none) would draw other batches and run another number
    of steps than the others, and the collectives would pair up wrong steps or wait forever: a DataError on every
    rank instead, naming what each read."""
    _, world = rank_world()
    got: list = [None] * world
    dist.all_gather_object(got, position)
    if any(g != got[0] for g in got):
        seen = ", ".join(f"rank {r}: " + ("no state" if g is None else f"stage {g[0]} step {g[1]}")
                         for r, g in enumerate(got))
        raise DataError(path, f"the ranks read different resume states ({seen}); every node must see the same "
                              "run folder (--out on a shared file system)")


def _barrier() -> None:
    if dist.is_available() and dist.is_initialized():
        dist.barrier()
