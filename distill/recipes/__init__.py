"""Recipes shipped as package data: TOML files, one folder per kind.

    table2/    the Table 2 recipes a user chooses between (distill.reproduce.presets.ReproPreset)
    students/  the shipped students' pre-training (distill.reproduce.presets.StudentRecipe)

Listing them imports nothing but the standard library, so that ``distill --help`` stays fast.
"""

from __future__ import annotations

from pathlib import Path

FOLDER = Path(__file__).resolve().parent


def shipped(kind: str) -> dict[str, Path]:
    """Name -> file of the recipes under distill/recipes/<kind>/, sorted by name."""
    return {p.stem: p for p in sorted((FOLDER / kind).glob("*.toml"))}


def preset_names() -> list[str]:
    """The Table 2 recipes the package ships, in the order a user meets them (smoke, cpu, paper, then the rest)."""
    order = {"smoke": 0, "cpu": 1, "paper": 2}
    return sorted(shipped("table2"), key=lambda n: (order.get(n, 3), n))
