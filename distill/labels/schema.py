"""The label contract every teacher returns and every shard stores (docs/design.md, Conventions).

Shapes and units (one sample, input resolution, L1 grid):
    d1    H×W float32, positive px: disparity of (L1, R1).
    d2    H×W float32, positive px: disparity of (L2, R2) of the same 3D point (KITTI disp_1), absolute.
    flow  H×W×2 float32 px: L1 → L2, (u right, v down).
    valid[c]       H×W bool per component c present.
    confidence[c]  H×W float32 in [0, 1], optional per component: how much the label of a pixel is trusted
                   (0 where invalid); a component without one is trusted 1 where valid (:meth:`Labels.confidence_of`).
    extras         named H×W arrays: GT ``noc_<c>`` masks (bool), ``obj_map`` (uint8), teacher
                   ``occlusion_<c>`` probabilities (float32 in [0, 1]).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

COMPONENTS: tuple[str, ...] = ("d1", "d2", "flow")


class LabelError(ValueError):
    """Labels that break the contract (wrong shape, NaN/inf on valid pixels, ...)."""


@dataclass(frozen=True)
class Labels:
    """One sample's labels; see the module docstring for shapes and units."""

    d1: np.ndarray | None = None
    d2: np.ndarray | None = None
    flow: np.ndarray | None = None
    valid: Mapping[str, np.ndarray] = field(default_factory=dict)
    confidence: Mapping[str, np.ndarray] = field(default_factory=dict)
    extras: Mapping[str, np.ndarray] = field(default_factory=dict)

    def components(self) -> tuple[str, ...]:
        """Names of the components present, in canonical order."""
        return tuple(c for c in COMPONENTS if getattr(self, c) is not None)

    def get(self, name: str) -> np.ndarray:
        """A component's values by name (``d1``, ``d2``, ``flow``)."""
        value = getattr(self, name, None)
        if name not in COMPONENTS or value is None:
            raise KeyError(name)
        return value

    def confidence_of(self, name: str) -> np.ndarray:
        """H×W float32 in [0, 1]: the stored confidence of component ``name``, else 1 where valid and 0 elsewhere."""
        if name in self.confidence:
            return self.confidence[name]
        return self.valid[name].astype(np.float32)

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the sample."""
        for c in self.components():
            return tuple(self.get(c).shape[:2])  # type: ignore[return-value]
        raise LabelError("labels hold no component")

    def validate(self, source: str = "labels") -> Labels:
        """Check the contract; returns self. Raises LabelError naming ``source`` and the problem."""
        comps = self.components()
        if not comps:
            raise LabelError(f"{source}: no component (d1, d2 or flow) present")
        h, w = self.shape
        for c in comps:
            arr = self.get(c)
            want = (h, w, 2) if c == "flow" else (h, w)
            if arr.shape != want:
                raise LabelError(f"{source}: {c} has shape {arr.shape}, expected {want}")
            if arr.dtype != np.float32:
                raise LabelError(f"{source}: {c} has dtype {arr.dtype}, expected float32")
            if c not in self.valid:
                raise LabelError(f"{source}: {c} has no validity mask")
            mask = self.valid[c]
            if mask.shape != (h, w) or mask.dtype != np.bool_:
                raise LabelError(f"{source}: valid[{c}] must be H×W bool, got {mask.shape} {mask.dtype}")
            # Fast path: the whole map finite (and, for disparities, non-negative) needs no masked copy.
            if np.isfinite(arr).all() and (c == "flow" or arr.size == 0 or arr.min() >= 0):
                continue
            vals = arr[mask]
            if vals.size and not np.isfinite(vals).all():
                bad = int((~np.isfinite(vals)).sum()) if c != "flow" else int((~np.isfinite(vals)).any(-1).sum())
                raise LabelError(f"{source}: {c} has {bad} NaN/inf values on pixels marked valid")
            if c != "flow" and vals.size and vals.min() < 0:
                raise LabelError(f"{source}: {c} has negative disparities (min {vals.min():.3f}); must be positive px")
        for c, conf in self.confidence.items():
            if c not in comps:
                raise LabelError(f"{source}: confidence for absent component {c}")
            if conf.shape != (h, w) or not np.isfinite(conf).all() or conf.min() < 0 or conf.max() > 1:
                raise LabelError(f"{source}: confidence[{c}] must be H×W finite in [0, 1]")
        for name, arr in self.extras.items():
            if arr.shape[:2] != (h, w):
                raise LabelError(f"{source}: extra {name} has shape {arr.shape}, expected ({h}, {w})")
        return self

    def arrays(self) -> dict[str, np.ndarray]:
        """Flat name → array view, the names used as HDF5 dataset names in a shard."""
        out: dict[str, np.ndarray] = {}
        for c in self.components():
            out[c] = self.get(c)
            out[f"valid_{c}"] = self.valid[c]
        for c, conf in self.confidence.items():
            out[f"conf_{c}"] = conf
        for name, arr in self.extras.items():
            out[f"extra_{name}"] = arr
        return out

    @classmethod
    def from_arrays(cls, arrays: Mapping[str, np.ndarray]) -> Labels:
        """Inverse of :meth:`arrays`."""
        kw: dict = {c: arrays.get(c) for c in COMPONENTS}
        valid = {k[6:]: v for k, v in arrays.items() if k.startswith("valid_")}
        conf = {k[5:]: v for k, v in arrays.items() if k.startswith("conf_")}
        extras = {k[6:]: v for k, v in arrays.items() if k.startswith("extra_")}
        return cls(**kw, valid=valid, confidence=conf, extras=extras)
