"""DWARF variants: one frozen config per name, one factory (``build_student``).

Parameter counts (a test checks them): full 19,618,196; dense-3dcorr 15,869,008; dense 13,500,892;
baseline 5,055,296, the paper's 19.62 / 15.87 / 13.50 / 5.06 M (docs/student.md).
"""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

from distill.labels.errors import ConfigError
from distill.student.config import DwarfConfig
from distill.student.model import DWARF

__all__ = ["VARIANTS", "DwarfConfig", "build_student", "variant_config"]  # DwarfConfig: its home is config.py

VARIANTS: dict[str, DwarfConfig] = {
    "full": DwarfConfig(name="full"),
    "dense-3dcorr": DwarfConfig(name="dense-3dcorr", refine=False),
    "dense": DwarfConfig(name="dense", corr3d=False, refine=False),
    "baseline": DwarfConfig(name="baseline", dense=False, corr3d=False, refine=False),
    # CPU experiments and tests: every switch of `full` on, widths ~1/4, search radius 3 (7 / 49 shifts), He init
    # and the correlation of unit features (DwarfConfig.cosine: without it, short runs ignore R1, L2 and R2)
    "tiny": DwarfConfig(
        name="tiny",
        enc_channels=(8, 12, 16, 24, 32, 48),
        est_channels=(32, 32, 24),
        head_channels=(16, 8),
        refine_channels=(32, 32, 32, 24, 16, 8),
        radius=3,
        init="kaiming",
        cosine=True,
    ),
}


def variant_config(variant: str = "full", **overrides: Any) -> DwarfConfig:
    """The config of a named variant with field overrides (ConfigError for unknown names/fields)."""
    if variant not in VARIANTS:
        raise ConfigError(f"unknown DWARF variant {variant!r}; expected one of {sorted(VARIANTS)}")
    known = {f.name for f in fields(DwarfConfig)}
    bad = set(overrides) - known
    if bad:
        raise ConfigError(f"unknown DWARF config fields: {sorted(bad)}")
    return replace(VARIANTS[variant], **overrides)


def build_student(variant: str = "full", **overrides: Any) -> DWARF:
    """Build a DWARF network: ``build_student("tiny")``, ``build_student("full", corr_impl="naive")``."""
    return DWARF(variant_config(variant, **overrides))
