"""distill.tomlconf: recipes as TOML, byte for byte round trips, and one-line refusals naming the key."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest

from distill import tomlconf
from distill.labels.errors import ConfigError
from distill.recipes import shipped
from distill.reproduce.presets import ReproPreset, StudentRecipe, get_preset

REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Inner:
    crop: tuple[int, int] = (320, 128)
    halvings: tuple[float, ...] | None = None


@dataclass(frozen=True)
class Outer:
    name: str
    lr0: float = 1e-4
    ema: float | None = None
    inner: Inner = field(default_factory=Inner)
    opts: dict = field(default_factory=dict)


def test_round_trip_is_exact_and_none_falls_back_to_its_default():
    x = Outer("a", lr0=8e-4, inner=Inner(halvings=(0.3, 0.45, 0.6)), opts={"k": "v"})
    text = tomlconf.dumps(x)
    assert "ema" not in text and "lr0 = 0.0008" in text and "[inner]" in text
    back = tomlconf.loads(Outer, text, "x.toml")
    assert back == x and tomlconf.dumps(back) == text
    assert tomlconf.loads(Outer, 'name = "b"\n', "x.toml") == Outer("b")


@pytest.mark.parametrize(("text", "message"), [
    ('name = "a"\nlr = 1\n', "x.toml: unknown key lr"),
    ('name = "a"\n[inner]\ncrop = [1]\n', "x.toml: inner.crop must hold 2 values, got 1"),
    ('name = "a"\nlr0 = "fast"\n', "x.toml: lr0 must be a finite number, got 'fast'"),
    ('name = "a"\nlr0 = nan\n', "x.toml: lr0 must be a finite number, got nan"),
    ('name = "a"\nlr0 = true\n', "x.toml: lr0 must be a finite number, got True"),
    ('lr0 = 1.0\n', "x.toml: missing key name"),
    ('name = "a"\n[inner]\nhalvings = "x"\n', "x.toml: inner.halvings must be an array"),
    ('name = = 1\n', "x.toml: not valid TOML"),
])
def test_bad_recipes_are_refused_with_the_file_and_the_key(text, message):
    with pytest.raises(ConfigError) as e:
        tomlconf.loads(Outer, text, "x.toml")
    assert str(e.value).startswith(message)


def test_a_none_where_the_default_is_not_none_cannot_be_written():
    @dataclass(frozen=True)
    class D:
        x: float | None = 1.0

    with pytest.raises(ConfigError, match="x: None cannot be written"):
        tomlconf.dumps(D(None))


TABLE_RECIPES = [*shipped("table2").values(), *sorted((REPO / "experiments" / "tables").glob("*.toml"))]


@pytest.mark.parametrize("path", TABLE_RECIPES, ids=lambda p: p.stem)
def test_every_table_recipe_loads_and_prints_back_to_its_own_text(path):
    recipe = get_preset(str(path))
    assert recipe.name == path.stem and path.suffix == ".toml"
    text = tomlconf.dumps(recipe)
    assert tomlconf.dumps(tomlconf.loads(ReproPreset, text, "printed")) == text
    assert tomlconf.loads(ReproPreset, text, "printed") == recipe


@pytest.mark.parametrize("path", shipped("students").values(), ids=lambda p: p.stem)
def test_every_student_recipe_loads(path):
    recipe = tomlconf.loads(StudentRecipe, path.read_text(), str(path))
    assert recipe.name == path.stem and recipe.pretrain.synth.sequences == 48


def test_a_shipped_name_and_its_file_give_one_recipe():
    assert get_preset("cpu") == get_preset(str(shipped("table2")["cpu"]))
    with pytest.raises(ConfigError, match="--preset: unknown recipe 'cpu-fast'; choose one of smoke, cpu, paper"):
        get_preset("cpu-fast")
    with pytest.raises(ConfigError, match="--preset nowhere.toml: no such recipe file"):
        get_preset("nowhere.toml")
