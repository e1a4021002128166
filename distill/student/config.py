"""DwarfConfig: the frozen description of one DWARF network (widths, ablation switches, search radii, units)."""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any

from distill.labels.errors import ConfigError
from distill.student.corr import IMPLS

INITS = ("xavier", "kaiming")  # DwarfConfig.init


@dataclass(frozen=True)
class DwarfConfig:
    """Everything that shapes a DWARF network.

    enc_channels: encoder widths of levels 1..6. est_channels / head_channels: backbone and per-head conv widths.
    refine_channels / refine_dilations: the level-2 context nets. dense / corr3d / refine: the ablation switches.
    radius: search radius of every correlation (4 -> 9 shifts in 1D, 81 in 2D). rz: depth radius of the 3D layer.
    scale: DWARF's unit scale (outputs are px / scale). corr_impl: distill.student.corr implementation (None=default).
    init: how the conv weights are drawn: "xavier" (the official slim default) or "kaiming" (He-uniform for
    LeakyReLU(0.1)). Xavier shrinks the features about 4x per encoder level, so the correlations, products of two
    features, start 1e-4 (level 2) to 1e-11 (level 6) of an O(1) signal.
    cosine: correlate unit-length features (each pixel's feature vector L2-normalised: the mean over channels is
    then the cosine similarity / C) instead of the raw ones (the official code). With raw features a run of a few
    thousand steps learns to ignore every correlation and predicts D1 and the flow from L1 alone
    (distill/student/views.py; docs/student.md, "Correlation of unit features").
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
    init: str = "xavier"
    cosine: bool = False

    def __post_init__(self) -> None:
        if len(self.enc_channels) != 6:
            raise ConfigError(f"enc_channels needs 6 widths (levels 1..6), got {self.enc_channels}")
        if self.radius < 1 or self.rz < 0:
            raise ConfigError(f"radius must be >= 1 and rz >= 0, got radius={self.radius} rz={self.rz}")
        if len(self.refine_channels) != len(self.refine_dilations):
            raise ConfigError("refine_channels and refine_dilations must have the same length")
        if self.init not in INITS:
            raise ConfigError(f"unknown init {self.init!r}; expected one of {INITS}")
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
