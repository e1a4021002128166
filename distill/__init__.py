"""distill: teachers → proxy labels (HDF5 shards + Parquet manifests) → DWARF student → KITTI metrics.

The public API (README "Python API", docs/design.md "The public API"), imported on first use so that
``import distill`` and the CLI start fast:

- :class:`LabelDataset` (a LABELS folder as a torch Dataset, with or without the trainer's :class:`Augment`);
- :func:`load_student` (a shipped student by name, default ``tiny-synthetic``, or a checkpoint's path → a DWARF
  ready for :func:`predict_pair`);
- :func:`build_student`, :func:`load_checkpoint` / :func:`save_checkpoint`, :func:`predict_pair` (one pair →
  d1, d2, flow in px), :func:`predict_split` (a KITTI split → submission PNGs), :func:`write_prediction`;
- :func:`evaluate_dirs` (the devkit's scores of a prediction folder) and :class:`EvalResult`.

Sub-packages, bottom to top: ``labels`` (the label contract), ``kitti`` and ``synth``, ``teachers``, ``student``,
``metrics`` and ``viz``, ``generate`` and ``training``, ``reproduce``, ``cli``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from distill.metrics import EvalResult, evaluate_dirs
    from distill.student import DWARF, build_student
    from distill.student.checkpoint import load_checkpoint, save_checkpoint
    from distill.student.inference import predict_pair
    from distill.student.predict import predict_split, write_prediction
    from distill.student.pretrained import load_student
    from distill.training.augment import Augment
    from distill.training.dataset import LabelDataset

from distill.version import __version__

_LAZY = {
    "Augment": "distill.training.augment",
    "DWARF": "distill.student",
    "EvalResult": "distill.metrics",
    "LabelDataset": "distill.training.dataset",
    "build_student": "distill.student",
    "evaluate_dirs": "distill.metrics",
    "load_checkpoint": "distill.student.checkpoint",
    "load_student": "distill.student.pretrained",
    "predict_pair": "distill.student.inference",
    "predict_split": "distill.student.predict",
    "save_checkpoint": "distill.student.checkpoint",
    "write_prediction": "distill.student.predict",
}

__all__ = [
    "DWARF",
    "Augment",
    "EvalResult",
    "LabelDataset",
    "__version__",
    "build_student",
    "evaluate_dirs",
    "load_checkpoint",
    "load_student",
    "predict_pair",
    "predict_split",
    "save_checkpoint",
    "write_prediction",
]


def __getattr__(name: str) -> object:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'distill' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_LAZY))
