"""Recipes shipped with the package: TOML files by kind, ``distill/recipes/<kind>/<name>.toml``.

- ``train/``: ``distill train --config`` files ([run], [train], [loop]; distill.training.config_file):
  ``quick`` (what ``distill train`` runs with neither --preset nor --config) and ``demo`` (the fine-tuning of
  ``distill demo``);
- ``table2/``: the Table 2 recipes a user chooses between (distill.reproduce.presets.ReproPreset):
  ``smoke``, ``cpu``, ``paper``;
- ``students/``: the shipped students' pre-training (distill.reproduce.presets.StudentRecipe).

    path = recipe_path("train", "demo")     # a real file, for read_config and for `distill train --config`

Listing them imports nothing heavy, so that ``distill --help`` stays fast.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from distill.labels.errors import ConfigError


def recipe_names(kind: str) -> tuple[str, ...]:
    """The names of the packaged recipes of ``kind`` (the TOML files' stems), sorted; () for an unknown kind."""
    folder = files(__name__).joinpath(kind)
    if not folder.is_dir():
        return ()
    return tuple(sorted(p.name[: -len(".toml")] for p in folder.iterdir() if p.name.endswith(".toml")))


def recipe_path(kind: str, name: str) -> Path:
    """The path of the packaged recipe ``<kind>/<name>.toml``; ConfigError naming the known ones when absent.

    The package is installed as plain files (a wheel or an editable install), so the resource is a file on disk.
    """
    ref = files(__name__).joinpath(kind).joinpath(f"{name}.toml")
    if not ref.is_file():
        known = ", ".join(recipe_names(kind)) or "none"
        raise ConfigError(f"no packaged {kind} recipe {name!r}; packaged: {known}")
    return Path(str(ref))


def shipped(kind: str) -> dict[str, Path]:
    """Name -> file of every packaged recipe of ``kind``, sorted by name."""
    return {name: recipe_path(kind, name) for name in recipe_names(kind)}


def preset_names() -> list[str]:
    """The Table 2 recipes the package ships, in the order a user meets them (smoke, cpu, paper, then the rest)."""
    order = {"smoke": 0, "cpu": 1, "paper": 2}
    return sorted(recipe_names("table2"), key=lambda n: (order.get(n, 3), n))
