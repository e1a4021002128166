"""DWARF variants: one frozen config per name, one factory (``build_student``).

Parameter counts (a test checks them): full 19,618,196; dense-3dcorr 15,869,008; dense 13,500,892;
baseline 5,055,296, the paper's 19.62 / 15.87 / 13.50 / 5.06 M (docs/student.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

from manifests.errors import ConfigError
from students.dwarf.corr import IMPLS


@dataclass(frozen=True)
class DwarfConfig:
    """Everything that shapes a DWARF network.

    enc_channels: encoder widths of levels 1..6. est_channels / head_channels: backbone and per-head conv widths.
    refine_channels / refine_dilations: the level-2 context nets. dense / corr3d / refine: the ablation switches.
    radius: search radius of every correlation (4 -> 9 shifts in 1D, 81 in 2D). rz: depth radius of the 3D layer.
    scale: DWARF's unit scale (outputs are px / scale). corr_impl: students.dwarf.corr implementation (None=default).
    """

    name: str = "full"
    enc_channels: tuple[int, ...] = (16, 32, 64, 96, 128, 196)
    est_channels: tuple[int, ...] = (128, 128, 96)
    head_channels: tuple[int, ...] = (64, 32)
    refine_channels: tuple[int, ...] = (128, 128, 128, 96, 64, 32)
    refine_dilations: tuple[int, ...] = (1, 2, 4, 8, 16, 1)
    dense: bool = True
    corr3d: bool = True
    refine: bool = True
    radius: int = 4
    rz: int = 0
    scale: float = 20.0
    corr_impl: str | None = None

    def __post_init__(self) -> None:
        if len(self.enc_channels) != 6:
            raise ConfigError(f"enc_channels needs 6 widths (levels 1..6), got {self.enc_channels}")
        if self.radius < 1 or self.rz < 0:
            raise ConfigError(f"radius must be >= 1 and rz >= 0, got radius={self.radius} rz={self.rz}")
        if len(self.refine_channels) != len(self.refine_dilations):
            raise ConfigError("refine_channels and refine_dilations must have the same length")
        if self.corr_impl is not None and self.corr_impl not in IMPLS:
            # here, not at the first forward: a checkpoint's config or a typo fails when the model is built
            raise ConfigError(f"unknown correlation impl {self.corr_impl!r}; expected one of {IMPLS} or None")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DwarfConfig:
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ConfigError(f"unknown DWARF config keys: {sorted(unknown)}")
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in d.items()})


VARIANTS: dict[str, DwarfConfig] = {
    "full": DwarfConfig(name="full"),
    "dense-3dcorr": DwarfConfig(name="dense-3dcorr", refine=False),
    "dense": DwarfConfig(name="dense", corr3d=False, refine=False),
    "baseline": DwarfConfig(name="baseline", dense=False, corr3d=False, refine=False),
    # CPU experiments and tests: every switch of `full` on, widths ~1/4, search radius 3 (7 / 49 shifts).
    "tiny": DwarfConfig(
        name="tiny",
        enc_channels=(8, 12, 16, 24, 32, 48),
        est_channels=(32, 32, 24),
        head_channels=(16, 8),
        refine_channels=(32, 32, 32, 24, 16, 8),
        radius=3,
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


def build_student(variant: str = "full", **overrides: Any):
    """Build a DWARF network: ``build_student("tiny")``, ``build_student("full", corr_impl="naive")``."""
    from students.dwarf.model import DWARF

    return DWARF(variant_config(variant, **overrides))
