"""The fixed sets of values that CLI options take, as ``str`` enums: typer validates them and ``--help`` lists them.

The values mirror the library's own tuples and registries (``distill.training.stages.SCHEDULES``, ``VARIANTS``, ...);
they are spelled out here so that ``distill --help`` imports no torch, and a test checks that both agree.
"""

from __future__ import annotations

from enum import Enum


class Choice(str, Enum):
    """A choice whose ``str()`` is its value, so that it prints and formats as the user typed it."""

    def __str__(self) -> str:
        return self.value


class Schedule(Choice):
    GT = "gt"
    PX = "px"
    PX_GT = "px+gt"
    PX_THEN_GT = "px-then-gt"
    FT3D = "ft3d"


class Variant(Choice):
    FULL = "full"
    DENSE_3DCORR = "dense-3dcorr"
    DENSE = "dense"
    BASELINE = "baseline"
    TINY = "tiny"


class TrainPreset(Choice):
    ABLATION = "ablation"
    PAPER = "paper"
    SMOKE = "smoke"


class SynthPreset(Choice):
    KITTI = "kitti"
    DEMO = "demo"
    TEST = "test"


class Split(Choice):
    TRAINING = "training"
    TESTING = "testing"
    MULTIVIEW = "multiview"
    MULTIVIEW_TESTING = "multiview-testing"


class Device(Choice):
    AUTO = "auto"
    CPU = "cpu"
    CUDA = "cuda"


class Precision(Choice):
    AUTO = "auto"
    FP32 = "fp32"
    BF16 = "bf16"
    FP16 = "fp16"


class Scale(Choice):
    AUTO = "auto"
    NATIVE = "native"


class Images(Choice):
    AUTO = "auto"
    KITTI = "kitti"
    SHARD = "shard"


class ImportTeacher(Choice):
    """The teachers whose released checkpoints ``distill teachers import`` converts."""

    DISPNET_CSS = "netdef-dispnet-css"
    FLOWNET_CSS = "netdef-flownet-css"
    OCC_FILL = "netdef-occ-fill"
    RAFT = "raft"
    RAFT_SMALL = "raft-small"
    RAFT_STEREO = "raft-stereo"
    RAFT_STEREO_REALTIME = "raft-stereo-realtime"


class Status(Choice):
    OK = "ok"
    FAILED = "failed"


DEVICE_HELP = ("auto: CUDA when this machine has a CUDA device, else cpu. "
               "A particular GPU: CUDA_VISIBLE_DEVICES.")


def cuda_present() -> bool:
    """Whether torch sees a CUDA device (False when torch is not installed)."""
    try:
        import torch
    except ImportError:
        return False
    return torch.cuda.is_available()


def resolve_device(device: Device | str, use_cuda: bool = True) -> str:
    """``auto`` becomes ``cuda`` when a CUDA device is present (and ``use_cuda``), else ``cpu``; others pass."""
    value = str(device)
    if value != Device.AUTO.value:
        return value
    return "cuda" if use_cuda and cuda_present() else "cpu"
