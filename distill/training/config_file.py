"""A run's configuration as TOML: what `distill train --config` / `--set` read, `--print-config` prints and every run
writes to RUN/config.toml.

    [run]    schedule, preset, variant, seed, root, labels, gt_labels, ft3d, init,
             train_sequences, val_sequences, gt_sequences            (TrainRequest fields; command-line options win)
    [train]  steps, gt_steps, batch, crop, pad_to, lr0, stage2_lr, proxy_valid_with, proxy_weight, color_p,
             zoom_p, ema, ema_warmup, halvings                                               (ScheduleConfig)
    [loop]   seed, workers, ckpt_every, val_every, stage_val_points, log_every, stop_at,
             precision                                                                            (LoopConfig)

Every section and key is optional. The file a run writes holds the resolved values (absolute paths, the
sequences the plan chose, the loop's validation interval), so ``distill train --config RUN/config.toml --out
OTHER`` trains the same run again. TOML is read here, at the command line's edge only: the plan takes the
in-memory configs.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from pathlib import Path

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the same parser as the tomli package
    import tomli as tomllib

import tomli_w

from distill import tomlconf
from distill.checks import MAX_SEED, ranged
from distill.labels.atomic import write_text_atomic
from distill.labels.errors import ConfigError
from distill.machine import PRECISIONS
from distill.training.loop import LoopConfig
from distill.training.stages import (
    PRESETS,
    PROXY_WEIGHTS,
    SCHEDULES,
    SMALLEST_CROP,
    ScheduleConfig,
    check_batch_memory,
    check_halvings,
)

CONFIG = "config.toml"
PATH_KEYS = ("root", "labels", "gt_labels", "ft3d", "init")
SEQUENCE_KEYS = ("train_sequences", "val_sequences", "gt_sequences")


@dataclass(frozen=True)
class RunSection:
    """The types and ranges of the [run] keys that are not sequences (the sequences are lists of integers ≥ 0).

    Never built, so without defaults: a [run] key left out takes TrainRequest's."""

    schedule: str
    preset: str
    variant: str
    seed: int = ranged(low=0, high=MAX_SEED)
    root: str
    labels: str
    gt_labels: str
    ft3d: str
    init: str


# each section's types and ranges are its dataclass's fields (distill.checks.ranged)
_SECTIONS = {"run": (RunSection, {f.name for f in fields(RunSection)} | set(SEQUENCE_KEYS)),
             "train": (ScheduleConfig, {f.name for f in fields(ScheduleConfig)}),
             "loop": (LoopConfig, {f.name for f in fields(LoopConfig)})}


def _check_choices(path, data: dict) -> None:
    """ConfigError naming the key for a [run] schedule, preset or variant, a [train] proxy_weight or a [loop]
    precision not known."""
    from distill.student.variants import VARIANTS

    known = {("run", "schedule"): SCHEDULES, ("run", "preset"): PRESETS, ("run", "variant"): tuple(VARIANTS),
             ("loop", "precision"): PRECISIONS, ("train", "proxy_weight"): PROXY_WEIGHTS}
    for (section, key), choices in known.items():
        value = data.get(section, {}).get(key)
        if value is not None and value not in choices:
            raise ConfigError(f"{path}: [{section}] {key} must be one of {', '.join(choices)}, got {value!r}")


def set_config_key(data: dict, item: str) -> dict:
    """``data`` with one ``--set SECTION.KEY=VALUE`` applied: VALUE is read as a TOML value (``1e-3``, ``[320, 128]``,
    ``true``, ``"x"``) and taken as a plain string when it is none (``gt``, ``own``)."""
    key, eq, raw = item.partition("=")
    section, dot, name = key.strip().partition(".")
    if not eq or not dot or not name or "." in name:
        raise ConfigError(f"--set {item}: expected SECTION.KEY=VALUE (e.g. train.lr0=1e-4)")
    if section not in _SECTIONS:
        raise ConfigError(f"--set {item}: unknown section {section!r}; known: {', '.join(_SECTIONS)}")
    return tomlconf.apply_set(data, item)


def read_config(path: Path | None, sets: tuple[str, ...] = ()) -> dict:
    """TrainRequest keyword arguments from a TOML file (or none) with ``--set`` overrides: the [run] keys, ``train``
    (a ScheduleConfig) and ``loop`` (the [loop] keys). ConfigError naming the file (or --set) and the key for
    anything unknown, mistyped or out of range."""
    data: dict = {}
    if path is not None:
        try:
            data = tomllib.loads(Path(path).read_text())
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as e:
            raise ConfigError(f"{path}: cannot read TOML config ({e})") from e
    for item in sets:
        data = set_config_key(data, item)
    if sets:
        path = f"{path} with --set" if path is not None else "--set"
    unknown = sorted(set(data) - set(_SECTIONS))
    for name, (_, keys) in _SECTIONS.items():
        section = data.get(name, {})
        if not isinstance(section, dict):
            raise ConfigError(f"{path}: [{name}] must be a table")
        unknown += sorted(set(section) - keys)
    if unknown:
        raise ConfigError(f"{path}: unknown config keys {unknown}")
    from distill.checks import config_fields

    for name, (cls, _) in _SECTIONS.items():
        config_fields(path, name, data.get(name, {}), cls)
    _check_choices(path, data)
    if data.get("train", {}).get("halvings") is not None:  # the schedule's own check, with the file and key named
        try:
            check_halvings(tuple(data["train"]["halvings"]))
        except ConfigError as e:
            raise ConfigError(f"{path}: [train] {e}") from e
    train = data.get("train", {})
    if train.get("batch") is not None:  # at the smallest crop a schedule may give it, unless [train] crop says
        check_batch_memory(train["batch"], tuple(train.get("crop") or SMALLEST_CROP), f"{path}: [train] batch")
    run = dict(data.get("run", {}))
    for key in SEQUENCE_KEYS:
        if key in run:
            seqs = run[key]
            if not (isinstance(seqs, list) and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0
                                                   for s in seqs)):
                raise ConfigError(f"{path}: [run] {key} must be a list of integers ≥ 0, got {seqs!r}")
            run[key] = tuple(seqs)
    for key in PATH_KEYS:
        if key in run:
            run[key] = Path(run[key])
    return {**run, "train": ScheduleConfig(**data.get("train", {})), "loop": dict(data.get("loop", {}))}


def resolved_config(plan) -> dict:
    """The run's configuration as plain TOML values: the request's [run] keys with the plan's sequences, the
    schedule's [train] overrides and the loop's resolved [loop] values (``None``, which TOML has not, is left out)."""
    req = plan.request
    run = {"schedule": req.schedule, "preset": req.preset, "variant": req.variant, "seed": req.seed}
    run.update({k: str(Path(getattr(req, k)).resolve()) for k in PATH_KEYS if getattr(req, k) is not None})
    seqs = {"train_sequences": plan.train_sequences, "val_sequences": plan.val_sequences,
            "gt_sequences": req.gt_sequences or ()}
    run.update({k: list(v) for k, v in seqs.items() if v})  # an empty list reads back as "none", not "default"
    train = {f.name: _plain(getattr(req.train, f.name)) for f in fields(ScheduleConfig)
             if getattr(req.train, f.name) is not None}
    loop = {k: getattr(plan.loop, k) for k in ("ckpt_every", "val_every", "log_every", "stop_at", "precision")
            if getattr(plan.loop, k) is not None}
    if plan.loop.stage_val_points:  # only when set: the configs of runs without it keep their keys
        loop["stage_val_points"] = plan.loop.stage_val_points
    if plan.loop.seed != req.seed:  # a [loop] seed that differs from the run's
        loop["seed"] = plan.loop.seed
    return {"run": run, "train": train, "loop": loop}


def _plain(value):
    return list(value) if isinstance(value, tuple) else value


def config_text(plan) -> str:
    """The resolved configuration as TOML (``distill train --print-config``; RUN/config.toml holds the same)."""
    return tomli_w.dumps(resolved_config(plan))


def write_config(plan) -> Path:
    """RUN/config.toml of ``plan`` (atomically)."""
    out = Path(plan.request.out)
    out.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out / CONFIG, config_text(plan))
    return out / CONFIG
