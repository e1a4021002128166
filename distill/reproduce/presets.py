"""Table 2 recipes: what data, which student, how many steps, which seeds; and the shipped students' pre-training.

A recipe is a TOML file in this schema (:class:`ReproPreset`, :class:`StudentRecipe`, read and written by
distill.tomlconf). The package ships the tables a user chooses between (distill/recipes/table2/):

smoke  the whole pipeline on a tree of a few sequences and a handful of steps: for the test suite.
cpu    the paper's ablation scaled to a 2-core machine: a synthetic KITTI tree of 200 sequences at 320x128 (GT only
       at 10->11, LiDAR-like sparsity; proxies on all 20 pairs), the tiny variant, 300 steps per cell on whole
       frames with a moving average of the weights, 3 seeds, every cell initialised from a shipped student
       pre-trained on a separate dense-GT tree (the stand-in for FlyingThings3D). Why each setting:
       docs/reproduce.md.
paper  the paper's ablation (docs/training.md): the real KITTI tree, the full model, 50k steps (Px->Gt 40k + 10k),
       lr 3e-5 halved at 25k/35k/45k, crop 896x320, batch 4, initialised from a FlyingThings3D run (--init).

Any other recipe is a file passed by path (``--preset FILE.toml``); the studies that led to the cpu table keep
theirs in experiments/tables/. The shipped students' recipes are distill/recipes/students/<name>.toml. Every
number's allowed range is its field's (distill.checks.ranged): loading a recipe and ``--set`` refuse the rest
with the key named.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from distill import tomlconf
from distill.checks import check_fields, ranged
from distill.labels.errors import ConfigError
from distill.recipes import preset_names, shipped
from distill.synth import SynthConfig
from distill.training.stages import (
    MAX_BATCH,
    MAX_SIDE,
    MAX_STEPS,
    PRESETS,
    VAL_POINTS,
    check_batch_memory,
    preset_defaults,
    schedule_field,
)

MAX_SEEDS = 100  # seeds per cell or point
MAX_WORKERS = 256  # processes (labelling, loading)
MAX_THREADS = 1024  # torch threads of a process


# the [train] knobs every cell key holds: a table that leaves one out takes its train_preset's value
_CELL_KNOBS = ("batch", "crop", "pad_to", "lr0", "stage2_lr")


@dataclass(frozen=True)
class TrainKnobs:
    """A table's [train]: the ScheduleConfig knobs of `distill train` for every cell (each field is
    ScheduleConfig's, with its range and None = preset_defaults' value under the recipe's ``train_preset``), and
    the table's own: ``steps`` (the whole run), ``gt_fraction``, ``val_points``, ``val_per_stage``."""

    # one-stage schedules; px-then-gt: steps = proxy stage + gt stage (split by gt_fraction)
    steps: int = ranged(low=1, high=MAX_STEPS)
    gt_fraction: float = ranged(0.2, 0, 1, open_low=True, open_high=True)  # Px→Gt: the paper's 40k + 10k of 50k
    batch: int | None = schedule_field("batch")
    crop: tuple[int, int] | None = schedule_field("crop")
    pad_to: tuple[int, int] | None = schedule_field("pad_to")
    lr0: float | None = schedule_field("lr0")
    stage2_lr: str | float | None = schedule_field("stage2_lr")
    # held-out validations per cell (the learning curve; training.curves judges it)
    val_points: int = ranged(VAL_POINTS, 0, 10_000)
    val_per_stage: bool = False  # val_points validations in each stage instead (LoopConfig.stage_val_points)
    color_p: float | None = schedule_field("color_p")  # None: the schedule's (the paper's KITTI augmentation)
    zoom_p: float | None = schedule_field("zoom_p")
    ema: float | None = schedule_field("ema")  # decay of the weights' moving average (None: none)
    ema_warmup: bool | None = schedule_field("ema_warmup")  # ramp the decay up from each stage's start
    # fractions of the steps after which lr0 is halved (None: 0.5, 0.7, 0.9 of the official integer boundaries)
    halvings: tuple[float, ...] | None = schedule_field("halvings", 0, 1)

    def __post_init__(self) -> None:
        for key in ("crop", "pad_to", "halvings"):
            if getattr(self, key) is not None:
                object.__setattr__(self, key, tuple(getattr(self, key)))
        check_fields(self)
        if self.batch is not None and self.crop is not None:
            check_batch_memory(self.batch, self.crop, "batch")

    def resolved(self, train_preset: str) -> TrainKnobs:
        """These knobs with the ones every cell's key carries (batch, crop, pad_to, lr0, stage2_lr) filled in from
        preset_defaults under ``train_preset`` where left out; the others stay None (the schedule's own)."""
        base = preset_defaults("px-then-gt", train_preset)
        return replace(self, **{k: getattr(base, k) for k in _CELL_KNOBS if getattr(self, k) is None})

    def schedule_config(self, schedule: str, valid_with: str | None = None) -> dict:
        """The [train] TOML table for ``schedule`` (the knobs resolved: see ``resolved``)."""
        missing = [k for k in _CELL_KNOBS if getattr(self, k) is None]
        if missing:
            raise ConfigError(f"[train] {', '.join(missing)}: not resolved against a preset (TrainKnobs.resolved)")
        out = {"batch": self.batch, "crop": list(self.crop), "pad_to": list(self.pad_to), "lr0": self.lr0}
        if schedule == "px-then-gt":
            gt = max(1, round(self.steps * self.gt_fraction))
            out.update(steps=self.steps - gt, gt_steps=gt, stage2_lr=self.stage2_lr)
        else:
            out["steps"] = self.steps
        if valid_with:
            out["proxy_valid_with"] = valid_with
        out.update({k: v for k, v in (("color_p", self.color_p), ("zoom_p", self.zoom_p), ("ema", self.ema))
                    if v is not None})
        if self.ema_warmup:  # only when set: the cells of the presets without it keep their keys
            out["ema_warmup"] = True
        if self.halvings is not None:  # likewise
            out["halvings"] = list(self.halvings)
        return out


# a student's [pretrain] knobs that are ScheduleConfig's, defaulting to preset_defaults("ft3d", "paper")
_PRETRAIN_KNOBS = ("lr0", "batch", "crop", "color_p", "zoom_p", "ema")


@dataclass(frozen=True)
class Pretrain:
    """The FlyingThings3D stand-in: a separate synthetic tree with dense GT, trained with the FT3D loss form.

    lr0, batch, crop, color_p, zoom_p and ema are ScheduleConfig's knobs: left out, they take FlyingThings3D's
    values (preset_defaults("ft3d", "paper"): 1e-4, 4, 768x384, 1.0, 0.5, 0.0), filled in on construction."""

    synth: SynthConfig
    # on the tree's dense GT (0: the translations of match_steps alone, then the validated stage)
    steps: int = ranged(low=0, high=MAX_STEPS)
    lr0: float | None = schedule_field("lr0")
    batch: int | None = schedule_field("batch")
    crop: tuple[int, int] | None = schedule_field("crop")
    color_p: float | None = schedule_field("color_p")  # FlyingThings3D's colour augmentation: always, officially
    zoom_p: float | None = schedule_field("zoom_p")
    ema: float | None = schedule_field("ema")  # decay of the weights' moving average (Stage.ema; 0: none)
    # a first stage on pure translations of the tree's own training images (distill.training.translations), at lr0
    # constant on random match_crop windows: it teaches the correlations to carry the answer (0: none)
    match_steps: int = ranged(0, 0, MAX_STEPS)
    match_batch: int = ranged(4, 1, MAX_BATCH)
    match_crop: tuple[int, int] = ranged((128, 64), 64, MAX_SIDE)
    model: dict = field(default_factory=dict)  # DwarfConfig overrides of the variant (build_student(variant, **model))

    def __post_init__(self) -> None:
        base = preset_defaults("ft3d", "paper")
        for key in _PRETRAIN_KNOBS:
            if getattr(self, key) is None:
                object.__setattr__(self, key, getattr(base, key))
        for key in ("crop", "match_crop"):
            object.__setattr__(self, key, tuple(getattr(self, key)))
        check_fields(self)
        check_batch_memory(self.batch, self.crop, "batch")
        check_batch_memory(self.match_batch, self.match_crop, "match_batch")


@dataclass(frozen=True)
class ReproPreset:
    name: str
    variant: str
    train: TrainKnobs
    train_preset: str  # distill.training.stages preset whose structure the cells use ("ablation" | "smoke")
    seeds: int = ranged(low=1, high=MAX_SEEDS)
    synth: SynthConfig | None = None  # the KITTI stand-in generated into OUT when --root is omitted
    pretrain: Pretrain | None = None  # None: --init is required (unless shipped_init)
    shipped_init: str | None = None  # a student of distill/student/pretrained/ (sha256 checked) instead of pre-training
    # `reproduce gt-scarcity`: numbers of GT sequences
    scarcity_counts: tuple[int, ...] = ranged((8, 32, 160), 1, 1_000_000)
    scarcity_seeds: int = ranged(2, 1, MAX_SEEDS)
    # None: distill.train.split_sequences (160–199 on a full tree)
    heldout: tuple[int, ...] | None = ranged(None, 0, 999_999)
    teacher: str = "distill.reproduce.teacher:RawOpenCVTeacher"
    teacher_kwargs: dict = field(default_factory=dict)
    gen_workers: int = ranged(0, 0, MAX_WORKERS)  # 0: in-process (no dask) for small trees
    loader_workers: int = ranged(1, 0, MAX_WORKERS)
    cost: str = ""

    def __post_init__(self) -> None:  # a [train] knob left out takes train_preset's value, so every cell key has it
        if self.train_preset not in PRESETS:
            raise ConfigError(f"train_preset must be one of {', '.join(PRESETS)}, got {self.train_preset!r}")
        object.__setattr__(self, "train", self.train.resolved(self.train_preset))


@dataclass(frozen=True)
class StudentRecipe:
    """A pre-trained student the repository ships (distill/student/pretrained/): how ``distill reproduce pretrain``
    rebuilds it. ``heldout`` sequences of the tree are never trained on; their dense multiview GT is the
    learning curve (distill.training.curves) and the figures recorded beside the weights."""

    name: str
    variant: str
    pretrain: Pretrain
    heldout: tuple[int, ...] = ranged(low=0, high=999_999)
    val_every: int = ranged(low=1, high=MAX_STEPS)
    threads: int = ranged(2, 0, MAX_THREADS)  # torch threads of the training process




def preset_file(name: str) -> Path:
    """The file of a shipped recipe name or of a path to a recipe; ConfigError naming --preset otherwise."""
    files = shipped("table2")
    if name in files:
        return files[name]
    path = Path(name)
    if path.suffix == ".toml":
        if not path.is_file():
            raise ConfigError(f"--preset {name}: no such recipe file")
        return path
    raise ConfigError(f"--preset: unknown recipe {name!r}; choose one of {', '.join(preset_names())} "
                      "or give a recipe file (.toml)")


def get_preset(name: str) -> ReproPreset:
    """A Table 2 recipe by shipped name or by path (``experiments/tables/<name>.toml``)."""
    path = preset_file(name)
    return tomlconf.loads(ReproPreset, path.read_text(encoding="utf-8"), str(path))


def student_names() -> list[str]:
    """The shipped students that ``distill reproduce pretrain`` rebuilds from their recipes."""
    return list(shipped("students"))


def student_recipe(name: str) -> StudentRecipe:
    """The pre-training recipe of a shipped student; ConfigError naming --student otherwise."""
    recipes = shipped("students")
    if name not in recipes:
        raise ConfigError(f"--student: unknown student {name!r}; choose one of {', '.join(recipes)}")
    return tomlconf.loads(StudentRecipe, recipes[name].read_text(encoding="utf-8"), str(recipes[name]))


def resolve_preset(preset: str | ReproPreset, sets: tuple[str, ...] = ()) -> ReproPreset:
    """A recipe (by name, path or value) with ``--set KEY=VALUE`` overrides (``seeds=6``, ``train.steps=600``)."""
    recipe = preset if isinstance(preset, ReproPreset) else get_preset(preset)
    if not sets:
        return recipe
    data = tomlconf.to_dict(recipe)
    for item in sets:
        data = tomlconf.apply_set(data, item)
    return tomlconf.from_dict(ReproPreset, data, "--set")
