"""The studies' Table 2 recipes by name: a shipped one, experiments/tables/<name>.toml, or a path."""

from __future__ import annotations

from pathlib import Path

TABLES = Path(__file__).resolve().parent / "tables"


def table_recipe(name: str):
    """The ReproPreset of ``name``: a shipped recipe, a study's recipe in experiments/tables/, or a .toml path."""
    from distill.recipes import preset_names
    from distill.reproduce.presets import get_preset

    if name in preset_names() or name.endswith(".toml"):
        return get_preset(name)
    return get_preset(str(TABLES / f"{name}.toml"))
