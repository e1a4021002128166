"""Training schedules as data: a schedule is a tuple of stages; a stage is a selection over manifests.

The schedules of the paper's ablation (docs/design.md, Splits; docs/training.md):
    gt          GT of the training split (pair 10→11) of the training sequences        (kitti_160)
    px          proxies of every multiview pair 00→01 … 19→20 of those sequences        (kitti_multiview_partial)
    px+gt       the px list with each 10→11 pair replaced by its GT                     (kitti_mixed)
    px-then-gt  px for the first stage, then gt
    ft3d        FlyingThings3D pre-training (its own Dataset, the 1.2M-step schedule)
Presets: ``ablation`` (Table 2: 50k; Px→Gt = 40k + 10k), ``paper`` (submission: 50k + 5k), ``smoke``.

Every knob of a run (ScheduleConfig: a train config's [train], a table's [train] through
distill.reproduce.presets.TrainKnobs, a student's [pretrain] through Pretrain) has one default: the value
``preset_defaults(schedule, preset)`` gives it (the table ``_PRESET`` and ``_FT3D`` below). The config classes
declare None (= that value) and their ranges, never a number of their own.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

from distill.checks import check_fields, ranged
from distill.labels.errors import ConfigError
from distill.training.augment import Augment
from distill.training.lr import LRSchedule, halvings, lr_at, scaled, shifted

SCHEDULES = ("gt", "px", "px+gt", "px-then-gt", "ft3d")
PROXY_WEIGHTS = ("mask", "confidence")  # Selection.weight
PRESETS = ("ablation", "paper", "smoke")
KITTI_HALVINGS = (25_000, 35_000, 45_000)
FT3D_STEPS = 1_200_000
FT3D_HALVINGS = (400_000, 600_000, 800_000, 1_000_000)
MAX_STEPS = 100_000_000  # steps of a stage
MAX_BATCH = 4096  # samples per step, before the memory check
MAX_SIDE = 16_384  # px of a crop or pad side
# bytes per pixel of one training sample as the loader holds it: 4 RGB float32 images (48), disparities and flow
# (4 float32: 16), 3 boolean validity masks (3)
SAMPLE_BYTES_PER_PX = 67
SMALLEST_CROP = (256, 64)  # the smallest crop any preset gives (smoke's)
# validations per run by default, a train run's (make_plan; [loop] val_every overrides) and a table cell's
# (TrainKnobs.val_points): the learning curve's resolution
VAL_POINTS = 10


@dataclass(frozen=True)
class Selection:
    """Which manifest rows a stage trains on.

    labels: "proxy" (the --labels dir) or "gt" (the --gt-labels dir); "ft3d" for a FlyingThings3D tree.
    split: manifest split ("multiview" for proxies, "training" for GT).
    replace_pair_with_gt: the px+gt mix: rows with this t are taken from the GT store instead.
    valid_with: prefix of boolean ``Labels.extras`` ANDed into the proxies' validity (``"consistent"``:
        extras consistent_d1/_d2/_flow, the teacher's consistency checks), so unreliable pixels are ignored.
    weight: each proxy pixel's loss weight: "mask" (1 where valid) or "confidence" (its ``Labels.confidence_of``,
        in [0, 1], 0 where invalid); GT rows weigh 1 where valid either way.
    """

    labels: str
    split: str
    replace_pair_with_gt: int | None = None
    valid_with: str | None = None
    weight: str = "mask"

    def __post_init__(self) -> None:
        if self.weight not in PROXY_WEIGHTS:
            raise ConfigError(f"proxy_weight must be one of {', '.join(PROXY_WEIGHTS)}, got {self.weight!r}")


@dataclass(frozen=True)
class Stage:
    name: str
    selection: Selection
    steps: int
    batch: int
    lr: LRSchedule
    loss: str = "kitti"  # "kitti" (level 2 at full res, α2 = 0.001) or "ft3d" (pyramid)
    augment: Augment = field(default_factory=Augment)
    # decay of an exponential moving average of the weights (0: none, the official code). With it, validation,
    # the stage's export and the next stage's start are the averaged weights: w̄ ← ema·w̄ + (1 − ema)·w per step.
    ema: float = 0.0
    # ramp the decay up as min(ema, (1 + n) / (10 + n)) after n steps (TensorFlow's num_updates rule), so that the
    # average never reaches back much further than a tenth of the steps the stage has run: with a fixed 0.99 a
    # 60-step stage would still hold 0.99⁶⁰ = 55 % of its starting weights at its end
    ema_warmup: bool = False

    def __post_init__(self) -> None:
        if not 0.0 <= self.ema < 1.0:
            raise ConfigError(f"stage {self.name!r}: ema must be in [0, 1), got {self.ema}")


@dataclass(frozen=True)
class ScheduleConfig:
    """Knobs a --config TOML may set (section [train]); None = the preset's value."""

    steps: int | None = ranged(None, 1, MAX_STEPS)  # total steps of the first stage (or of a one-stage schedule)
    gt_steps: int | None = ranged(None, 1, MAX_STEPS)  # steps of the GT stage of px-then-gt
    batch: int | None = ranged(None, 1, MAX_BATCH)  # and batch × crop must fit in memory (check_batch_memory)
    crop: tuple[int, int] | None = ranged(None, 64, MAX_SIDE)
    pad_to: tuple[int, int] | None = ranged(None, 1, MAX_SIDE)
    lr0: float | None = ranged(None, 0, 1, open_low=True)
    # the GT stage's learning rate (ambiguous in the paper): "continue" the global piecewise schedule,
    # "restart" it (the code's retrain: true), "own": lr0 halved after the same fractions of the GT stage's own
    # steps (a restart whose halvings fall inside the stage), or a float multiplying the first stage's final value.
    stage2_lr: str | float | None = ranged(None, 0, 100, open_low=True)
    # proxy stages only: AND these boolean extras into label validity (Selection.valid_with), e.g. "consistent"
    proxy_valid_with: str | None = None
    # proxy stages only: each proxy pixel's loss weight, "mask" or "confidence" (Selection.weight); None: "mask"
    proxy_weight: str | None = None
    # probabilities of the colour and zoom augmentations (0 turns each off; the crop is then the only randomness)
    color_p: float | None = ranged(None, 0, 1)
    zoom_p: float | None = ranged(None, 0, 1)
    # decay of the weights' moving average (Stage.ema); 0 or None: the plain weights, as the official code
    ema: float | None = ranged(None, 0, 1, open_high=True)
    ema_warmup: bool | None = None  # Stage.ema_warmup; None: off
    # fractions of the run's steps (both stages of px-then-gt; the proxy stage under "paper") after which lr0 is
    # halved, in increasing order; None: the official 25k/35k/45k of 50k (0.5, 0.7, 0.9; "paper": 0.5, 0.7)
    halvings: tuple[float, ...] | None = None  # check_halvings: increasing, in (0, 1)

    def __post_init__(self) -> None:  # sizes as tuples whether given as tuples or as TOML / JSON lists
        for key in ("crop", "pad_to", "halvings"):
            if getattr(self, key) is not None:
                object.__setattr__(self, key, tuple(getattr(self, key)))
        check_fields(self)

    def over(self, base: ScheduleConfig) -> ScheduleConfig:
        """``base`` with every knob this config sets (not None) taking this config's value."""
        return replace(base, **{f.name: v for f in fields(self) if (v := getattr(self, f.name)) is not None})


def schedule_field(name: str, *in_range):
    """A dataclass field for ScheduleConfig's knob ``name`` in another recipe class (a table's [train], a student's
    [pretrain]): its default, None (= preset_defaults' value), so the knob has one default, and its range, or
    ``ranged(None, *in_range)``'s where ScheduleConfig checks the knob otherwise (halvings: check_halvings)."""
    f = {f.name: f for f in fields(ScheduleConfig)}[name]
    if in_range:
        return ranged(f.default, *in_range, open_low=True, open_high=True)
    return field(default=f.default, metadata=f.metadata)


PX = Selection("proxy", "multiview")
GT = Selection("gt", "training")
MIX = Selection("proxy", "multiview", replace_pair_with_gt=10)

_OFFICIAL = Augment()  # the official KITTI augmentation: crop, pad_to and the colour and zoom probabilities
_KITTI = ScheduleConfig(batch=4, crop=_OFFICIAL.crop, pad_to=_OFFICIAL.pad_to, lr0=3e-5, stage2_lr="continue",
                        proxy_weight="mask", color_p=_OFFICIAL.color_p, zoom_p=_OFFICIAL.zoom_p, ema=0.0,
                        ema_warmup=False)
# per preset: the KITTI defaults, the steps of a one-stage schedule and (proxy, GT) steps of px-then-gt
_PRESET = {
    "ablation": (_KITTI, 50_000, (40_000, 10_000)),
    "paper": (replace(_KITTI, stage2_lr=0.25), 50_000, (50_000, 5_000)),
    "smoke": (replace(_KITTI, batch=2, crop=SMALLEST_CROP, pad_to=SMALLEST_CROP), 6, (4, 2)),
}
# FlyingThings3D pre-training (also the shipped students' [pretrain]): lr 1e-4, batch 4, crop 768x384, always the
# colour augmentation; "smoke" a few steps of batch 2 at 256x128, every other preset the 1.2M-step schedule
_FT3D = ScheduleConfig(steps=FT3D_STEPS, batch=4, crop=(768, 384), pad_to=(768, 384), lr0=1e-4, color_p=1.0,
                       zoom_p=_OFFICIAL.zoom_p, ema=0.0, ema_warmup=False)
_FT3D_SMOKE = replace(_FT3D, steps=8, batch=2, crop=(256, 128), pad_to=(256, 128))


def preset_defaults(schedule: str, preset: str) -> ScheduleConfig:
    """The default of every [train] knob of ``schedule`` under ``preset``: the one place a knob's default lives.

    None left in the result means "none" (proxy_valid_with) or "the official form" (halvings: the 25k/35k/45k of
    50k in integers; under "paper" 25k/35k of the proxy stage); for one-stage schedules gt_steps is unused.
    """
    if schedule not in SCHEDULES:
        raise ConfigError(f"unknown schedule {schedule!r}; choose one of {', '.join(SCHEDULES)}")
    if schedule == "ft3d":
        return _FT3D_SMOKE if preset == "smoke" else _FT3D
    if preset not in _PRESET:
        raise ConfigError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    kitti, one, (first, second) = _PRESET[preset]
    if schedule == "px-then-gt":
        return replace(kitti, steps=first, gt_steps=second)
    return replace(kitti, steps=one)


def check_batch_memory(batch: int, crop: tuple[int, int], arg: str) -> None:
    """ConfigError naming ``arg`` when one batch of ``crop``-sized samples does not fit in this machine's memory
    (batch × crop pixels × SAMPLE_BYTES_PER_PX; the network's activations come on top)."""
    from distill.machine import memory_bytes

    need, have = batch * crop[0] * crop[1] * SAMPLE_BYTES_PER_PX, memory_bytes()
    if have is not None and need > have:
        most = have // (crop[0] * crop[1] * SAMPLE_BYTES_PER_PX)
        raise ConfigError(f"{arg} {batch}: {batch} samples of {crop[0]}x{crop[1]} px need {need / 2**30:.3g} GiB, "
                          f"more than this machine's memory ({have / 2**30:.3g} GiB): at most {most} at this crop")


def check_halvings(fractions: tuple[float, ...]) -> tuple[float, ...]:
    """``fractions`` if they increase strictly within (0, 1), else ConfigError naming them."""
    if any(not 0 < f < 1 for f in fractions) or list(fractions) != sorted(set(fractions)):
        raise ConfigError(f"halvings must be increasing fractions of the steps in (0, 1), got {list(fractions)}")
    return fractions


def _kitti_lr(total: int, lr0: float, preset: str, fractions: tuple[float, ...] | None = None) -> LRSchedule:
    """lr0 halved after each of ``fractions`` of ``total`` steps; None: the official 25k/35k/45k of 50k, scaled."""
    if fractions is None:  # in integers, so every schedule of the official form keeps its exact boundaries
        official = KITTI_HALVINGS[:2] if preset == "paper" else KITTI_HALVINGS  # paper: 25k, 35k of the proxy stage
        return halvings(lr0, tuple(round(b * total / 50_000) for b in official))
    return halvings(lr0, tuple(round(f * total) for f in check_halvings(fractions)))


def build_schedule(name: str, preset: str = "ablation", cfg: ScheduleConfig = ScheduleConfig()) -> tuple[Stage, ...]:
    """The stages of schedule ``name`` under ``preset`` (see module docstring), overridden by ``cfg``."""
    if name not in SCHEDULES:
        raise ConfigError(f"unknown schedule {name!r}; choose one of {', '.join(SCHEDULES)}")
    if name == "ft3d":
        return (ft3d_stage(preset, cfg),)
    c = cfg.over(preset_defaults(name, preset))
    if c.crop[0] % 64 or c.crop[1] % 64:
        raise ConfigError(f"crop {c.crop} must be multiples of 64 (DWARF's 6-level pyramid)")
    check_batch_memory(c.batch, c.crop, "[train] batch")
    aug = Augment(pad_to=c.pad_to, crop=c.crop, color_p=c.color_p, zoom_p=c.zoom_p)
    px_sel = replace(PX, valid_with=c.proxy_valid_with, weight=c.proxy_weight)
    ema = {"ema": c.ema, "ema_warmup": c.ema_warmup}
    if name != "px-then-gt":
        sel = {"gt": GT, "px": px_sel, "px+gt": replace(MIX, valid_with=c.proxy_valid_with, weight=c.proxy_weight)}
        return (Stage(name, sel[name], c.steps, c.batch, _kitti_lr(c.steps, c.lr0, preset, c.halvings), augment=aug,
                      **ema),)
    # ablation: one 50k budget split 40k + 10k (Table 2), so the halvings sit at 25k/35k/45k of the whole;
    # paper: the 50k proxy stage has its own 25k/35k halvings, the 5k GT stage follows.
    base = _kitti_lr(c.steps + c.gt_steps if preset != "paper" else c.steps, c.lr0, preset, c.halvings)
    first = Stage("px", px_sel, c.steps, c.batch, base, augment=aug, **ema)
    own = _kitti_lr(c.gt_steps, c.lr0, preset, c.halvings)  # the run's halving fractions, of the GT stage's steps
    second = Stage("gt", GT, c.gt_steps, c.batch, second_stage_lr(base, c.steps, c.stage2_lr, own), augment=aug,
                   **ema)
    return (first, second)


def second_stage_lr(first: LRSchedule, first_steps: int, mode: str | float, own: LRSchedule) -> LRSchedule:
    """The GT stage's schedule: "continue" the global one ``first``, "restart" it, the stage's ``own`` (lr0 halved
    after the run's fractions of the GT stage's steps), or a factor of the last value."""
    if mode == "continue":
        return shifted(first, first_steps)
    if mode == "restart":
        return first
    if mode == "own":
        return own
    try:
        factor = float(mode)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"stage2_lr must be 'continue', 'restart', 'own' or a number, got {mode!r}") from e
    return scaled(LRSchedule((), (lr_at(first, first_steps - 1),)), factor)


def ft3d_lr(lr0: float, steps: int) -> LRSchedule:
    """FlyingThings3D's schedule: ``lr0`` halved at 400k/600k/800k/1M of 1.2M steps, scaled to ``steps``."""
    return halvings(lr0, tuple(round(b * steps / FT3D_STEPS) for b in FT3D_HALVINGS))


def ft3d_stage(preset: str = "paper", cfg: ScheduleConfig = ScheduleConfig()) -> Stage:
    """FlyingThings3D pre-training (preset_defaults("ft3d", preset), overridden by ``cfg``): lr 1e-4 halved at
    400k/600k/800k/1M of 1.2M steps, batch 4, crop 768×384, windows of the whole frame (pad_to = crop)."""
    c = cfg.over(preset_defaults("ft3d", preset))
    check_batch_memory(c.batch, c.crop, "[train] batch")
    aug = Augment(pad_to=c.crop, crop=c.crop, color_p=c.color_p, zoom_p=c.zoom_p)
    return Stage("ft3d", Selection("ft3d", "train"), c.steps, c.batch, ft3d_lr(c.lr0, c.steps), loss="ft3d",
                 augment=aug, ema=c.ema, ema_warmup=c.ema_warmup)
