"""Label sources: the Teacher protocol (four RGB images in, one ``Labels`` per sample out) and FileSource.

A Teacher's inputs are numpy uint8 N×H×W×3 RGB batches (L1, R1, L2, R2 of N samples of one size). Outputs
are ``distill.labels.Labels`` at input resolution in positive pixels: D1, F1 (L1 → L2), D2 (t+1 disparity of
the same 3D point on the L1 grid), each with validity and, where the teacher has one, confidence
(docs/design.md, Conventions). Model-internal conventions (netdef's x/255 − 0.4, negative disparities)
never leave the adapter.

A FileSource gives the same Labels from files that come with a sample instead of from its images: KITTI's
ground truth (distill.teachers.gt). Both kinds are registered, listed and run by ``distill generate`` alike; the
generator tells them apart by :func:`reads_files`, never by name. Optional class attributes of either kind:
``splits`` (the splits it can label; absent: every split) and ``cannot_label`` (why ``generate`` must refuse
it, for a registered building block such as netdef-occ-fill; absent: it labels).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import re
import sys
from collections.abc import Mapping
from dataclasses import asdict, dataclass, is_dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from distill.labels.errors import ConfigError
from distill.labels.schema import Labels


@dataclass(frozen=True)
class TeacherInfo:
    """What ``distill teachers list`` prints and the manifest's provenance records."""

    name: str
    version: str
    components: tuple[str, ...]  # of "d1", "d2", "flow"
    extras: tuple[str, ...]  # e.g. "valid", "confidence", "occlusion"
    parameters: int  # 0 for weight-free teachers
    weights_loaded: bool
    weights_available: bool
    weights_sha256: str | None  # sha256 of the weights file, None if weight-free or not loaded
    device: str


@runtime_checkable
class LabelSource(Protocol):
    """What every label source has: identity, provenance and placement (a Teacher or a FileSource)."""

    name: str
    version: str
    components: tuple[str, ...]

    def info(self) -> TeacherInfo:
        """Name, version, components, parameter count, weights state."""
        ...

    def config_hash(self) -> str:
        """sha256 (hex) of the source's knobs; goes into every manifest row it labels."""
        ...

    def to(self, device: str) -> LabelSource:
        """Place the source on ``cpu`` or ``cuda[:i]`` (a weight-free one stays on the CPU); returns self."""
        ...


@runtime_checkable
class Teacher(LabelSource, Protocol):
    """A labeller of stereo pairs at t and t+1."""

    def predict(self, l1: np.ndarray, r1: np.ndarray, l2: np.ndarray, r2: np.ndarray) -> list[Labels]:
        """Label a batch. Shape: each input N×H×W×3 uint8 RGB; returns N Labels of H×W."""
        ...


@runtime_checkable
class FileSource(LabelSource, Protocol):
    """A labeller that reads a sample's label files (folder name → path, as ``Sample.gt``) instead of its images."""

    def read_files(self, files: Mapping[str, str]) -> Labels:
        """The labels of one sample from its files; DataError naming a missing or broken file."""
        ...


def reads_files(source: object) -> bool:
    """Whether ``source`` (an instance or a class) is a FileSource, labelling from files rather than images."""
    return callable(getattr(source, "read_files", None))


def config_digest(config: Any) -> str:
    """Stable sha256 of a (frozen dataclass) config: sorted-key JSON of its fields."""
    data = asdict(config) if is_dataclass(config) else dict(config)
    blob = json.dumps(data, sort_keys=True, default=str).encode()
    return hashlib.sha256(blob).hexdigest()


def check_batch(l1: np.ndarray, r1: np.ndarray, l2: np.ndarray, r2: np.ndarray) -> tuple[int, int, int]:
    """Validate four N×H×W×3 uint8 batches of one size; returns (N, H, W)."""
    shapes = {a.shape for a in (l1, r1, l2, r2)}
    if len(shapes) != 1:
        raise ValueError(f"teacher inputs differ in shape: {sorted(shapes)}")
    shape = shapes.pop()
    if len(shape) != 4 or shape[3] != 3:
        raise ValueError(f"teacher inputs must be N×H×W×3, got {shape}")
    for a in (l1, r1, l2, r2):
        if a.dtype != np.uint8:
            raise ValueError(f"teacher inputs must be uint8 RGB, got {a.dtype}")
    return shape[0], shape[1], shape[2]


_DEVICE = re.compile(r"^(cpu|cuda(:\d+)?)$")


def check_device(device: str) -> str:
    """Validate a device string (``cpu``, ``cuda``, ``cuda:i``); ConfigError otherwise. Returns it unchanged."""
    dev = str(device)
    if not _DEVICE.match(dev):
        raise ConfigError(f"unknown device {dev!r}; use cpu, cuda or cuda:<index>")
    return dev


def inference_mode() -> contextlib.AbstractContextManager:
    """``torch.inference_mode()`` when torch is already loaded (a torch teacher), else a no-op.

    Teachers wrap ``predict`` in it; weight-free teachers never import torch through it.
    """
    torch = sys.modules.get("torch")
    return torch.inference_mode() if torch is not None else contextlib.nullcontext()
