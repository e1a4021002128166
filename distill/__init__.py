"""distill: teachers → proxy labels (HDF5 shards + Parquet manifests) → DWARF student → KITTI metrics.

Public API on top of ``students`` (README "Python API"): :func:`predict_split` (a KITTI split → submission PNGs)
and :func:`write_prediction` (one predicted pair → PNGs). Imported on first use, so the CLI starts fast.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from distill.predict import predict_split, write_prediction

__version__ = "0.1.0"

_LAZY = {"predict_split": "distill.predict", "write_prediction": "distill.predict"}

__all__ = ["__version__", "predict_split", "write_prediction"]


def __getattr__(name: str) -> object:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'distill' has no attribute {name!r}")
