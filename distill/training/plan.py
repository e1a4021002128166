"""`distill train`'s plan: resolve a schedule into stages over manifests and a validation split.

    plan = make_plan(TrainRequest(schedule="px-then-gt", root=KITTI, labels=L, gt_labels=G, out=RUN,
                                  train=ScheduleConfig(steps=400), loop={"log_every": 10}))
    print(describe(plan)); result = distill.training.run.run(plan)

The request holds in-memory configs (``distill.training.config_file`` reads a TOML file into them at the command
line); the plan holds the stages, each stage's selected rows and the LabelStores they come from, opened once.
Validation: sequences 160–199 when the tree holds them all (the ablation split), else the last fifth
of the tree's training sequences (the output says which); the training selection is the rest, and
a training selection that overlaps the validation sequences is refused (ConfigError).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path

from distill.kitti.sequences import format_sequences as _ranges  # "0-159,170"
from distill.labels.errors import ConfigError
from distill.labels.schema import Labels
from distill.labels.store import LabelStore
from distill.machine import train_precision
from distill.training.data import StoreItem, masked_components
from distill.training.loop import LoopConfig
from distill.training.lr import change_points
from distill.training.stages import VAL_POINTS, ScheduleConfig, Stage, build_schedule

ABLATION_VAL = tuple(range(160, 200))


@dataclass(frozen=True)
class TrainRequest:
    schedule: str
    out: Path
    root: Path | None = None
    labels: Path | None = None
    gt_labels: Path | None = None
    ft3d: Path | None = None
    variant: str = "full"
    preset: str = "ablation"
    init: Path | None = None  # a checkpoint, or a shipped student's name (distill student list)
    resume: bool = False
    device: str = "cpu"
    seed: int = LoopConfig.seed  # the loop's default (a dataclass field's default is its class attribute)
    train_sequences: tuple[int, ...] | None = None
    val_sequences: tuple[int, ...] | None = None
    # GT rows (gt stages, the px+gt mix) only from these training sequences; proxies still cover them all
    # (how much GT a run has: `distill reproduce gt-scarcity`)
    gt_sequences: tuple[int, ...] | None = None
    images: str = "auto"  # "auto" | "kitti" | "shard" (distill.training.data.StoreSource; the same pixels either way)
    workers: int = LoopConfig.workers
    train: ScheduleConfig = field(default_factory=ScheduleConfig)  # over the preset's values
    loop: Mapping[str, int] = field(default_factory=dict)  # LoopConfig fields over the plan's defaults


@dataclass(frozen=True)
class Plan:
    request: TrainRequest
    stages: tuple[Stage, ...]
    items: tuple[tuple[StoreItem, ...], ...]  # per stage (empty for ft3d)
    train_sequences: tuple[int, ...]
    val_sequences: tuple[int, ...]
    val_note: str
    loop: LoopConfig = field(default_factory=LoopConfig)
    stores: Mapping[str, LabelStore] = field(default_factory=dict)  # "proxy" / "gt": the stores the items are of
    precision_note: str = ""  # why loop.precision is what it is ("auto: this CPU has no native bf16, ...")
    skip_notes: tuple[str, ...] = ()  # per label set read: the samples of the selection without labels, and why
    # an experiment's change of the labels every stage reads (StoreSource's transform; see with_label_transform):
    # not part of the request, so it enters no run key or RUN/config.toml
    label_transform: Callable[[StoreItem, Labels], Labels] | None = None


def split_sequences(tree_sequences: list[int], preset: str) -> tuple[tuple[int, ...], tuple[int, ...], str]:
    """(train, val, note) for a tree holding ``tree_sequences`` in its training split."""
    seqs = sorted(set(tree_sequences))
    if preset == "paper":
        return tuple(seqs), (), "no validation: the paper preset trains on every sequence (submission)"
    if set(ABLATION_VAL) <= set(seqs):
        val = ABLATION_VAL
        note = "validation on sequences 160-199 (the ablation split)"
    else:
        k = max(1, len(seqs) // 5)
        val = tuple(seqs[-k:])
        note = f"validation on the last fifth of this tree's sequences: {_ranges(val)} ({len(val)} of {len(seqs)})"
    return tuple(s for s in seqs if s not in val), val, note


def _store(path: Path | None, what: str, schedule: str) -> LabelStore:
    if path is None:
        raise ConfigError(f"schedule {schedule} needs {what}")
    from distill.checks import labels_dir

    return LabelStore(labels_dir(path, what.split()[0]))


def _check_gt_source(store, path: Path) -> None:
    """The GT stage trains on ground truth only: a label set holding another source's rows is refused."""
    other = sorted(set(store.table(status=None).column("source").to_pylist()) - {"gt"})
    if other:
        raise ConfigError(f"--gt-labels {path}: holds labels of source {', '.join(other)}, not ground truth "
                          "(write GT labels with distill generate --teacher gt)")


def _check_stored_images(stores: dict, items: tuple[tuple[StoreItem, ...], ...], req: TrainRequest) -> None:
    """--images shard: every shard the stages read must hold the input images (generate --store-images)."""
    seen: set[tuple[str, str]] = set()
    for item in (i for stage in items for i in stage):
        store = stores[item.store]
        shard = store.row(item.sample_id)["shard"]
        if (item.store, shard) in seen:
            continue
        seen.add((item.store, shard))
        if not store.has_images(item.sample_id):
            where = req.labels if item.store == "proxy" else req.gt_labels
            raise ConfigError(f"--images shard: {where}/{shard} holds no images (generate with --store-images, "
                              "or train with --images auto)")


def _check_valid_with(stages: tuple[Stage, ...], stores: dict, items: tuple[tuple[StoreItem, ...], ...],
                      req: TrainRequest) -> None:
    """[train] proxy_valid_with = PREFIX: the proxy labels must carry boolean extras PREFIX_<component> (the
    opencv-raw teacher's consistent_d1/_d2/_flow), by the rule training masks with (distill.training.data.and_extras),
    checked on the first proxy row before any step."""
    for stage, chosen in zip(stages, items, strict=True):
        prefix = stage.selection.valid_with
        first = next((i for i in chosen if i.store == "proxy"), None)
        if not prefix or first is None:
            continue
        if not masked_components(stores["proxy"].read(first.sample_id), prefix):
            raise ConfigError(f"--labels {req.labels}: the labels carry no '{prefix}_<component>' extras, which "
                              f"[train] proxy_valid_with = {prefix!r} needs (teacher opencv-raw writes "
                              "consistent_*); drop proxy_valid_with or label with that teacher")


def _check_weight(stages: tuple[Stage, ...], stores: dict, items: tuple[tuple[StoreItem, ...], ...],
                  req: TrainRequest) -> None:
    """[train] proxy_weight = "confidence": the proxy labels must carry a confidence (checked on the first proxy
    row before any step); without one every weight would be the mask."""
    for stage, chosen in zip(stages, items, strict=True):
        first = next((i for i in chosen if i.store == "proxy"), None)
        if stage.selection.weight != "confidence" or first is None:
            continue
        if not stores["proxy"].read(first.sample_id, extras=False).confidence:
            raise ConfigError(f"--labels {req.labels}: the labels carry no confidence, which [train] proxy_weight = "
                              "'confidence' needs (teachers opencv, opencv-raw, flow-stereo write one); drop "
                              "proxy_weight or label with such a teacher")


def _select(stage: Stage, stores: dict, train: tuple[int, ...], req: TrainRequest) -> tuple[StoreItem, ...]:
    sel = stage.selection
    gt_seqs = req.gt_sequences if req.gt_sequences is not None else train
    if sel.labels == "gt":
        gt = stores["gt"]
        items = [StoreItem("gt", s) for s in gt.ids(split=sel.split, sequences=gt_seqs)]
        where = req.gt_labels
    else:
        px = stores["proxy"]
        rows = px.table(split=sel.split, sequences=train).select(["sample_id", "t"]).to_pylist()
        items = [StoreItem("proxy", r["sample_id"]) for r in rows if r["t"] != sel.replace_pair_with_gt]
        where = req.labels
        if sel.replace_pair_with_gt is not None:
            gt_rows = stores["gt"].table(split="training", sequences=gt_seqs).select(["sample_id", "t"]).to_pylist()
            items += [StoreItem("gt", r["sample_id"]) for r in gt_rows if r["t"] == sel.replace_pair_with_gt]
    if not items:
        raise ConfigError(f"{where}: no usable '{sel.split}' rows for sequences {_ranges(train)} (stage {stage.name})")
    return tuple(items)


def make_plan(req: TrainRequest) -> Plan:
    """Stages, per-stage selections and the validation split; raises ConfigError on any inconsistency."""
    import distill.checks as _checks
    from distill.student.variants import VARIANTS

    _checks.check_field(LoopConfig, "seed", req.seed, "--seed")
    _checks.check_field(LoopConfig, "workers", req.workers, "--workers")
    if req.variant not in VARIANTS:
        raise ConfigError(f"--variant must be one of {', '.join(VARIANTS)}, got {req.variant!r}")
    _checks.out_dir(req.out, "--out")
    _checks.device(req.device)
    if req.init is not None:  # a shipped student's name or a checkpoint's path: the plan holds the file
        from distill.student.pretrained import resolve_checkpoint

        req = replace(req, init=resolve_checkpoint(req.init, "--init"))
    if req.images not in ("auto", "kitti", "shard"):
        raise ConfigError(f"--images must be auto, kitti or shard, got {req.images!r}")
    stages = build_schedule(req.schedule, req.preset, req.train)
    total = sum(st.steps for st in stages)
    loop = replace(LoopConfig(seed=req.seed, workers=req.workers, val_every=max(1, total // VAL_POINTS),
                              precision="auto"), **req.loop)
    precision, why = train_precision(loop.precision, req.device)
    loop, why = replace(loop, precision=precision), f"precision {precision} ({why})"
    if req.schedule == "ft3d":
        if req.ft3d is None:
            raise ConfigError("schedule ft3d needs --ft3d ROOT (a FlyingThings3D subset tree)")
        return Plan(req, stages, ((),), (), (), "no KITTI validation during FlyingThings3D pre-training", loop,
                    precision_note=why)
    if req.root is None:
        raise ConfigError(f"schedule {req.schedule} needs --root KITTI (images and validation GT)")
    from distill.kitti import list_samples

    tree = [s.seq for s in list_samples(req.root, "training", usable_only=False)]
    from distill.kitti.sequences import check_selection

    for arg, sel in (("--train-sequences", req.train_sequences), ("--val-sequences", req.val_sequences)):
        if sel is not None:
            check_selection(sel, tree, arg, f"the training split of {req.root}")
    train, val, note = split_sequences(tree, req.preset)
    if req.val_sequences is not None:
        val, note = tuple(req.val_sequences), f"validation on sequences {_ranges(req.val_sequences)} (as asked)"
    if req.train_sequences is not None:
        train = tuple(req.train_sequences)
    else:
        train = tuple(s for s in train if s not in val)
    if req.gt_sequences is not None and not set(req.gt_sequences) <= set(train):
        raise ConfigError(f"GT sequences {_ranges(sorted(set(req.gt_sequences) - set(train)))} are not training "
                          "sequences")
    overlap = sorted(set(train) & set(val))
    if overlap:
        raise ConfigError(f"training sequences overlap the validation sequences: {_ranges(overlap)}")
    needs = {s.selection.labels for s in stages} | ({"gt"} if any(s.selection.replace_pair_with_gt is not None
                                                                  for s in stages) else set())
    stores = {}
    if "proxy" in needs:
        stores["proxy"] = _store(req.labels, "--labels LABELS (proxy labels)", req.schedule)
    if "gt" in needs:
        stores["gt"] = _store(req.gt_labels, "--gt-labels GTLABELS (distill generate --teacher gt)", req.schedule)
        _check_gt_source(stores["gt"], req.gt_labels)
    items = tuple(_select(st, stores, train, req) for st in stages)
    _check_valid_with(stages, stores, items, req)
    _check_weight(stages, stores, items, req)
    if req.images == "shard":
        _check_stored_images(stores, items, req)
    return Plan(req, stages, items, train, val, note, loop, stores, why, _skip_notes(stages, stores, train, req))


def _skip_notes(stages: tuple[Stage, ...], stores: dict, train: tuple[int, ...], req: TrainRequest) -> tuple[str, ...]:
    """skipped_line of each (label set, split) the stages select from, once each."""
    from distill.training.skipped import skipped_line

    seen, notes = set(), []
    gt_seqs = req.gt_sequences if req.gt_sequences is not None else train
    for st in stages:
        sel = st.selection
        name, where = ("gt", req.gt_labels) if sel.labels == "gt" else ("proxy", req.labels)
        seqs = gt_seqs if name == "gt" else train
        if (name, sel.split) in seen or name not in stores:
            continue
        seen.add((name, sel.split))
        line = skipped_line(stores[name], sel.split, seqs, f"--{'gt-' if name == 'gt' else ''}labels {where}")
        if line:
            notes.append(line)
    return tuple(notes)


# Hooks of experiments (experiments/lr_check's probes): each returns a changed copy of a plan made by make_plan, to
# run as it is (distill.reproduce.cells.run_cell's edit_plan). None changes plan.request, so the run's key and
# RUN/config.toml stay those of the request: the caller's run folder must say what was changed.

def with_label_transform(plan: Plan, transform: Callable[[StoreItem, Labels], Labels]) -> Plan:
    """``plan`` whose stages read ``transform(item, labels)`` in place of each row's labels (after the transform the
    plan had already, so successive calls apply in their order). ``transform`` must pickle where DataLoader workers
    do not fork (distill.training.data.StoreSource)."""
    first = plan.label_transform
    if first is None:
        return replace(plan, label_transform=transform)
    return replace(plan, label_transform=_Chained(first, transform))


@dataclass(frozen=True)
class _Chained:
    """``second(item, first(item, labels))``: picklable when both are."""

    first: Callable[[StoreItem, Labels], Labels]
    second: Callable[[StoreItem, Labels], Labels]

    def __call__(self, item: StoreItem, labels: Labels) -> Labels:
        return self.second(item, self.first(item, labels))


def with_items(plan: Plan, keep: Callable[[StoreItem], bool]) -> Plan:
    """``plan`` whose stages train only on the rows ``keep`` accepts; ConfigError if a stage is left with none."""
    items = tuple(tuple(i for i in stage if keep(i)) for stage in plan.items)
    for st, before, after in zip(plan.stages, plan.items, items, strict=True):
        if before and not after:
            raise ConfigError(f"stage {st.name}: no rows left to train on")
    return replace(plan, items=items)


def without_halvings(plan: Plan) -> Plan:
    """``plan`` with every stage's learning rate as ``[train] halvings = []`` would make it (lr0 for every step of
    each stage; a factor ``stage2_lr`` scales lr0), the rest of the plan unchanged."""
    req = plan.request
    flat = build_schedule(req.schedule, req.preset, replace(req.train, halvings=()))
    return replace(plan, stages=tuple(replace(st, lr=f.lr) for st, f in zip(plan.stages, flat, strict=True)))


def describe(plan: Plan) -> dict:
    """What --dry-run prints: stages, samples, steps, learning rates, the split."""
    out = {"schedule": plan.request.schedule, "preset": plan.request.preset, "variant": plan.request.variant,
           "train_sequences": _ranges(plan.train_sequences), "val_sequences": _ranges(plan.val_sequences),
           "validation": plan.val_note, "precision": plan.loop.precision, "precision_note": plan.precision_note,
           "skipped": list(plan.skip_notes),
           "stages": []}
    for st, items in zip(plan.stages, plan.items, strict=True):
        n_gt = sum(1 for i in items if i.store == "gt")
        out["stages"].append({
            "name": st.name, "labels": st.selection.labels, "split": st.selection.split,
            "samples": len(items), "of_which_gt": n_gt, "steps": st.steps, "batch": st.batch,
            "crop": list(st.augment.crop), "loss": st.loss, "ema": st.ema, "ema_warmup": st.ema_warmup,
            "lr": [[s, lr] for s, lr in change_points(st.lr, st.steps)]})
    return out
