"""The one range mechanism of numbers (distill.checks: ``ranged`` fields, ``check_value`` / ``check_fields``): a
value at a bound passes, one past it fails, nan and ±inf always fail, and the message names what the user wrote.
The same ranges hold in the dataclasses themselves, in TOML recipes (distill.tomlconf) and in train configs."""

from __future__ import annotations

import dataclasses
import math

import pytest

from distill import tomlconf
from distill.checks import Range, check_field, check_fields, check_value, field_range, ranged
from distill.labels.errors import ConfigError


@dataclasses.dataclass(frozen=True)
class Knobs:
    count: int = ranged(1, 1, 10)
    rate: float = ranged(0.5, 0, 1, open_low=True)
    share: float = ranged(0.5, 0, 1, open_high=True)
    size: tuple[int, int] = ranged((64, 64), 64, 128)
    free: float = 3.0

    def __post_init__(self) -> None:
        check_fields(self)


@pytest.mark.parametrize(("name", "good", "bad"), [
    ("count", (1, 10), (0, 11, -1)),
    ("rate", (1e-300, 1.0), (0.0, 1.0000001, -1.0, 1e300)),
    ("share", (0.0, 0.999), (1.0, -1e-9)),
    ("size", ((64, 128), (128, 64)), ((63, 64), (64, 129))),
])
def test_at_the_bound_passes_past_it_fails(name, good, bad):
    for v in good:
        check_field(Knobs, name, v, f"--{name}")
    for v in bad:
        with pytest.raises(ConfigError, match=rf"^--{name} must be "):
            check_field(Knobs, name, v, f"--{name}")


@pytest.mark.parametrize("v", [math.nan, math.inf, -math.inf])
def test_nan_and_inf_never_pass(v):
    for rng in (Range(), Range(0), Range(None, 1), Range(-math.inf, math.inf)):
        with pytest.raises(ConfigError, match="nan|inf"):
            check_value(v, rng, "--x")
    with pytest.raises(ConfigError):
        check_value([1.0, v], Range(0, 2), "--x")


def test_an_int_too_large_for_a_float_is_compared_exactly():
    check_value(10**400, Range(0), "--x")
    with pytest.raises(ConfigError, match="^--count must be in"):
        check_field(Knobs, "count", 10**400, "--count")


def test_the_message_names_the_users_spelling_and_the_range():
    with pytest.raises(ConfigError) as e:
        check_field(Knobs, "rate", 1e300, "--set train.rate")
    assert str(e.value) == "--set train.rate must be in (0, 1], got 1e+300"
    with pytest.raises(ConfigError, match=r"^cfg.toml: \[k\] count must be in \[1, 10\], got 0$"):
        check_fields(Knobs, {"count": 0}, {"count": "cfg.toml: [k] count"})
    assert Range(1).words() == "≥ 1" and Range(0, open_low=True).words() == "> 0"
    assert Range(0, 1, True, True).words() == "in (0, 1)"


def test_unranged_fields_none_strings_and_booleans_are_left_to_the_type_checks():
    assert field_range(Knobs, "free") is None and field_range(Knobs, "nope") is None
    check_field(Knobs, "free", 1e300, "--free")
    for v in (None, "continue", True):
        check_value(v, Range(0, 1), "--x")


def test_the_dataclass_holds_its_own_ranges_and_tomlconf_names_the_key():
    with pytest.raises(ConfigError, match="^count must be"):
        Knobs(count=0)
    assert tomlconf.loads(Knobs, "count = 10\nsize = [128, 64]\n", "k.toml") == Knobs(count=10, size=(128, 64))
    with pytest.raises(ConfigError, match=r"^k.toml: size must be in \[64, 128\], got \(64, 512\)$"):
        tomlconf.loads(Knobs, "size = [64, 512]\n", "k.toml")
    with pytest.raises(ConfigError, match=r"^k.toml: rate must be a finite number, got nan$"):
        tomlconf.loads(Knobs, "rate = nan\n", "k.toml")


def test_the_shipped_dataclasses_declare_ranges():
    from distill.generate.plan import GenerateConfig
    from distill.reproduce.presets import Pretrain, ReproPreset, TrainKnobs
    from distill.synth import SynthConfig
    from distill.training.loop import LoopConfig
    from distill.training.stages import ScheduleConfig

    assert field_range(SynthConfig, "noise_sigma") == Range(0, 64)
    assert field_range(ScheduleConfig, "lr0") == Range(0, 1, open_low=True)
    for cls in (SynthConfig, ScheduleConfig, LoopConfig, TrainKnobs, Pretrain, ReproPreset, GenerateConfig):
        numbers = [f.name for f in dataclasses.fields(cls) if f.type in ("int", "float", "int | None",
                                                                        "float | None")]
        assert numbers and all(field_range(cls, n) is not None for n in numbers), cls


def test_train_config_batch_past_memory_names_the_key_and_the_limit(tmp_path, monkeypatch):
    import distill.machine
    from distill.training.config_file import read_config

    monkeypatch.setattr(distill.machine, "memory_bytes", lambda: 2**30)
    f = tmp_path / "c.toml"
    f.write_text("[train]\nbatch = 64\ncrop = [256, 64]\n")  # 64 × 16384 px × 67 B = 67 MiB: fits in 1 GiB
    assert read_config(f)["train"].batch == 64
    f.write_text("[train]\nbatch = 1024\ncrop = [256, 64]\n")  # 1.05 GiB
    with pytest.raises(ConfigError, match=r"c.toml: \[train\] batch 1024: .* memory \(1 GiB\): at most 978"):
        read_config(f)


def test_synth_size_past_memory_names_both_options(monkeypatch):
    import distill.machine
    from distill.synth import SynthConfig

    monkeypatch.setattr(distill.machine, "memory_bytes", lambda: 2**30)
    SynthConfig(width=1024, height=1024)  # 400 MiB
    with pytest.raises(ConfigError, match=r"^--width × --height 4096x1024: .* memory \(1 GiB\)"):
        SynthConfig(width=4096, height=1024)


def test_generate_batch_past_memory_names_the_option(monkeypatch):
    from types import SimpleNamespace

    import distill.machine
    from distill.generate.plan import check_batch_memory

    monkeypatch.setattr(distill.machine, "memory_bytes", lambda: 2**30)
    sample = SimpleNamespace(width=1024, height=1024)
    check_batch_memory([SimpleNamespace(samples=(sample,) * 16)], 16)  # 16 × 1 Mpx × 64 B = 1 GiB: fits
    with pytest.raises(ConfigError, match=r"^--batch-size 17: 17 samples .* memory \(1 GiB\): at most 16$"):
        check_batch_memory([SimpleNamespace(samples=(sample,) * 17)], 17)
    check_batch_memory([SimpleNamespace(samples=(sample,) * 4)], 17)  # a call holds at most a shard's samples
