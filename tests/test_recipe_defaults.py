"""One default per knob: the recipe classes declare each knob's default in one place, and the learning rate (and
every other ScheduleConfig knob) of a train preset, a table's cell and a student's pre-training is read from
distill.training.stages.preset_defaults."""

from __future__ import annotations

import dataclasses
from dataclasses import replace

import pytest

from distill.training import stages
from distill.training.stages import PRESETS, SCHEDULES, ScheduleConfig, build_schedule, ft3d_stage, preset_defaults


def _schema():
    from distill.reproduce.presets import Pretrain, ReproPreset, StudentRecipe, TrainKnobs
    from distill.training.config_file import RunSection
    from distill.training.loop import LoopConfig

    return (ScheduleConfig, LoopConfig, RunSection, TrainKnobs, Pretrain, ReproPreset, StudentRecipe)


def _default(f: dataclasses.Field):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def test_no_knob_has_a_default_in_two_recipe_classes():
    owners: dict[str, list[str]] = {}
    for cls in _schema():
        for f in dataclasses.fields(cls):
            if _default(f) not in (None, dataclasses.MISSING):
                owners.setdefault(f.name, []).append(cls.__name__)
    twice = {name: classes for name, classes in owners.items() if len(classes) > 1}
    assert twice == {}
    assert owners["gt_fraction"] == ["TrainKnobs"] and owners["ckpt_every"] == ["LoopConfig"]  # the check sees them


def test_the_schedule_knobs_of_the_other_classes_are_schedule_configs_fields():
    from distill.checks import field_range
    from distill.reproduce.presets import Pretrain, TrainKnobs

    knobs = {f.name for f in dataclasses.fields(ScheduleConfig)}
    assert all(f.default is None for f in dataclasses.fields(ScheduleConfig))  # None: preset_defaults' value
    shared = {cls: knobs & {f.name for f in dataclasses.fields(cls)} - {"steps"} for cls in (TrainKnobs, Pretrain)}
    # steps is each class's own: a table's whole run (both stages), a pre-training's (0 allowed: translations alone)
    assert shared[TrainKnobs] == {"batch", "crop", "pad_to", "lr0", "stage2_lr", "color_p", "zoom_p", "ema",
                                  "ema_warmup", "halvings"}
    assert shared[Pretrain] == {"lr0", "batch", "crop", "color_p", "zoom_p", "ema"}
    for cls, names in shared.items():
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for name in names - {"halvings"}:  # halvings: a table's range; ScheduleConfig's check is check_halvings
            assert fields[name].default is None and field_range(cls, name) == field_range(ScheduleConfig, name), name


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("schedule", SCHEDULES)
def test_preset_defaults_set_every_knob_but_the_optional_ones(schedule, preset):
    c = preset_defaults(schedule, preset)
    unset = {f.name for f in dataclasses.fields(c) if getattr(c, f.name) is None}
    optional = {"proxy_valid_with", "halvings"} | ({"gt_steps"} if schedule in ("gt", "px", "px+gt") else set())
    assert unset == optional | ({"stage2_lr", "proxy_weight", "gt_steps"} if schedule == "ft3d" else set())


def test_the_official_values_are_the_tables():
    assert preset_defaults("gt", "ablation").lr0 == 3e-5 and preset_defaults("ft3d", "paper").lr0 == 1e-4
    assert (preset_defaults("px-then-gt", "paper").steps, preset_defaults("px-then-gt", "paper").gt_steps) \
        == (50_000, 5_000)
    assert preset_defaults("px-then-gt", "paper").stage2_lr == 0.25
    assert (preset_defaults("gt", "smoke").steps, preset_defaults("gt", "smoke").batch) == (6, 2)
    assert preset_defaults("ft3d", "smoke").steps == 8 and preset_defaults("ft3d", "ablation").steps == 1_200_000


def test_the_learning_rate_of_every_path_is_read_from_the_one_table(monkeypatch):
    """Change lr0 in the table alone: train --preset, a table's cells and a pre-training all follow it."""
    from distill import tomlconf
    from distill.reproduce.presets import Pretrain, ReproPreset, get_preset
    from distill.synth import SynthConfig

    for preset in PRESETS:
        kitti, one, two = stages._PRESET[preset]
        monkeypatch.setitem(stages._PRESET, preset, (replace(kitti, lr0=0.0123), one, two))
    monkeypatch.setattr(stages, "_FT3D", replace(stages._FT3D, lr0=0.0456))
    monkeypatch.setattr(stages, "_FT3D_SMOKE", replace(stages._FT3D_SMOKE, lr0=0.0789))
    for preset in PRESETS:  # distill train --preset ablation | paper | smoke, every schedule
        for schedule in ("gt", "px", "px+gt", "px-then-gt"):
            # the first stage starts at lr0 (px-then-gt's GT stage continues its schedule)
            assert build_schedule(schedule, preset)[0].lr.values[0] == 0.0123, (schedule, preset)
    assert ft3d_stage("paper").lr.values[0] == 0.0456 and ft3d_stage("smoke").lr.values[0] == 0.0789
    assert Pretrain(SynthConfig(), steps=10).lr0 == 0.0456  # a student's [pretrain] without lr0
    # a table recipe without [train] lr0 (the smoke table's, with the key left out): its cells carry the table's
    data = tomlconf.to_dict(get_preset("smoke"))
    del data["train"]["lr0"], data["pretrain"]["lr0"]
    recipe = tomlconf.from_dict(ReproPreset, data, "t.toml")
    assert recipe.train.lr0 == 0.0123 and recipe.pretrain.lr0 == 0.0456
    assert recipe.train.schedule_config("px-then-gt")["lr0"] == 0.0123
    # a set value wins over the table everywhere
    assert build_schedule("gt", "ablation", ScheduleConfig(lr0=2e-4))[0].lr.values[0] == 2e-4


def test_a_left_out_table_knob_takes_the_train_presets_value():
    from distill.reproduce.presets import TrainKnobs

    knobs = TrainKnobs(steps=10).resolved("smoke")
    smoke = preset_defaults("px-then-gt", "smoke")
    assert (knobs.batch, knobs.crop, knobs.pad_to, knobs.lr0, knobs.stage2_lr) == \
        (smoke.batch, smoke.crop, smoke.pad_to, smoke.lr0, smoke.stage2_lr)
    assert (knobs.color_p, knobs.zoom_p, knobs.ema, knobs.halvings) == (None,) * 4  # the schedule's, not in the key
    assert TrainKnobs(steps=10, batch=3).resolved("ablation").batch == 3
    with pytest.raises(ValueError, match=r"\[train\] batch, crop, pad_to, lr0, stage2_lr: not resolved"):
        TrainKnobs(steps=10).schedule_config("gt")
