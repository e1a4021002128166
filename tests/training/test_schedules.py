import pytest

from distill.labels.errors import ConfigError
from distill.training.lr import LRSchedule, halvings, lr_at, shifted
from distill.training.stages import ScheduleConfig, build_schedule


def test_piecewise_constant_as_tf():
    s = halvings(3e-5, (25_000, 35_000, 45_000))
    assert lr_at(s, 0) == 3e-5
    assert lr_at(s, 25_000) == 3e-5  # TF: global_step > boundary
    assert lr_at(s, 25_001) == 1.5e-5
    assert lr_at(s, 49_999) == 3e-5 / 8


def test_shifted_continues_the_global_schedule():
    s = halvings(1.0, (3, 7, 9))
    for k in range(12):
        t = shifted(s, k)
        assert [lr_at(t, i) for i in range(20)] == [lr_at(s, i + k) for i in range(20)]


def test_bad_schedule_refused():
    with pytest.raises(ConfigError):
        LRSchedule((5,), (1.0,))
    with pytest.raises(ConfigError):
        build_schedule("px", "ablation", ScheduleConfig(crop=(900, 320)))
    with pytest.raises(ConfigError):
        build_schedule("nope")


def test_ablation_px_then_gt_is_40k_plus_10k_of_one_schedule():
    px, gt = build_schedule("px-then-gt", "ablation")
    assert (px.steps, gt.steps, px.batch, px.augment.crop) == (40_000, 10_000, 4, (896, 320))
    assert (px.selection.labels, px.selection.split, gt.selection.labels) == ("proxy", "multiview", "gt")
    assert lr_at(px.lr, 30_000) == 1.5e-5
    assert lr_at(gt.lr, 0) == 3e-5 / 4  # global step 40k
    assert lr_at(gt.lr, 5_001) == 3e-5 / 8  # global step 45,001


def test_paper_and_options_for_the_second_stage_lr():
    px, gt = build_schedule("px-then-gt", "paper")
    assert (px.steps, gt.steps) == (50_000, 5_000)
    assert lr_at(px.lr, 49_999) == 3e-5 / 4
    assert lr_at(gt.lr, 0) == pytest.approx(3e-5 / 16)  # ×0.25 of the last value (documented default)
    _, gt2 = build_schedule("px-then-gt", "paper", ScheduleConfig(stage2_lr="restart"))
    assert lr_at(gt2.lr, 0) == 3e-5
    _, gt3 = build_schedule("px-then-gt", "paper", ScheduleConfig(stage2_lr="own"))
    assert gt3.lr.boundaries == (2_500, 3_500) and lr_at(gt3.lr, 0) == 3e-5  # paper's 25k/35k of 50k, of the 5k


def test_one_stage_schedules_and_ft3d():
    (mix,) = build_schedule("px+gt")
    assert mix.selection.replace_pair_with_gt == 10 and mix.steps == 50_000
    (ft,) = build_schedule("ft3d", "paper")
    assert ft.steps == 1_200_000 and ft.augment.crop == (768, 384) and ft.loss == "ft3d"
    assert lr_at(ft.lr, 400_001) == 5e-5 and lr_at(ft.lr, 1_000_001) == 1e-4 / 16


def test_halvings_move_the_lr_drops_to_fractions_of_the_whole_run():
    px, gt = build_schedule("px-then-gt", "ablation", ScheduleConfig(steps=1200, gt_steps=300, lr0=3e-4,
                                                                      halvings=(0.4, 0.6)))
    assert px.lr.boundaries == (600, 900) and lr_at(px.lr, 600) == 3e-4 and lr_at(px.lr, 601) == 1.5e-4
    assert [lr_at(gt.lr, s) for s in (0, 299)] == [3e-4 / 4, 3e-4 / 4]  # the GT stage lies past both drops
    _, own = build_schedule("px-then-gt", "ablation", ScheduleConfig(steps=1200, gt_steps=300, lr0=3e-4,
                                                                     halvings=(0.4, 0.6), stage2_lr="own"))
    assert own.lr.boundaries == (120, 180)  # 40 and 60 % of the GT stage's own 300 steps
    assert [lr_at(own.lr, s) for s in (0, 120, 121, 181, 299)] == [3e-4, 3e-4, 1.5e-4, 7.5e-5, 7.5e-5]
    _, own_official = build_schedule("px-then-gt", "ablation", ScheduleConfig(steps=800, gt_steps=200,
                                                                              stage2_lr="own"))
    assert own_official.lr.boundaries == (100, 140, 180)  # the official 25k/35k/45k of 50k, scaled to 200
    (one,) = build_schedule("gt", "ablation", ScheduleConfig(steps=1500, lr0=3e-4, halvings=()))
    assert lr_at(one.lr, 1499) == 3e-4  # no halvings: a constant rate
    (official,) = build_schedule("gt", "ablation", ScheduleConfig(steps=900))
    assert official.lr.boundaries == (450, 630, 810)  # None keeps the official 25k/35k/45k of 50k
    for bad in ((0.6, 0.4), (0.5, 0.5), (0.0, 0.5), (0.5, 1.0)):
        with pytest.raises(ConfigError, match="halvings must be increasing fractions"):
            build_schedule("gt", "ablation", ScheduleConfig(steps=900, halvings=bad))


def test_config_reads_halvings_and_names_the_key_of_a_bad_one(tmp_path):
    from distill.training.config_file import read_config

    f = tmp_path / "c.toml"
    f.write_text("[train]\nhalvings = [0.4, 0.6]\n")
    assert read_config(f)["train"].halvings == (0.4, 0.6)
    for bad in ("[0.4, 1.5]", "[0.6, 0.4]", "[0.0, 0.5]"):
        f.write_text(f"[train]\nhalvings = {bad}\n")
        with pytest.raises(ConfigError, match=r"c.toml: \[train\] halvings must be increasing fractions of the "
                                               r"steps in \(0, 1\), got \["):
            read_config(f)
    f.write_text("[train]\nhalvings = 0.5\n")
    with pytest.raises(ConfigError, match=r"c.toml: \[train\] halvings must be a list of numbers, got 0.5"):
        read_config(f)
