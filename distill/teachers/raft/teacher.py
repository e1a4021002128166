"""``raft`` and ``raft-small``: F1 = RAFT(L1 → L2) as a flow teacher (R1, R2 are not read).

Options:
- ``weights``: a safetensors file from ``distill teachers import raft|raft-small``, or the released ``.pth`` itself
  (princeton-vl's or torchvision's); a folder stands for its ``raft.safetensors`` / ``raft-small.safetensors``.
  Without it ``$DISTILL_RAFT_WEIGHTS`` (such a folder) is tried; with neither the teacher refuses to be built, in
  one line saying where the checkpoints are.
- ``iters``: update iterations, 12 by default as the model's (the KITTI evaluation uses 24).
- ``padding``: ``kitti`` (all height padding at the bottom, the KITTI evaluation's) or ``sintel`` (split).
- ``precision``: ``fp32``, or ``bf16`` autocast of the encoders and update blocks (the correlation stays fp32).

Labels: flow in px on the L1 grid (u right, v down), valid where finite; no confidence.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from distill.labels.errors import ConfigError
from distill.labels.schema import Labels
from distill.labels.shard import sha256_file
from distill.teachers.base import TeacherInfo, check_batch, check_device, config_digest
from distill.teachers.raft.model import MIN_SIZE, pad, padding, unpad
from distill.teachers.raft.weights import build, load_weights

ENV_DIR = "DISTILL_RAFT_WEIGHTS"
WHERE = ("get the released checkpoints with princeton-vl/RAFT's download_models.sh (models.zip: raft-things, "
         "raft-sintel, raft-kitti, raft-small .pth) or torchvision's Raft_Large_Weights / Raft_Small_Weights files, "
         "then pass --teacher-weights FILE (after `distill teachers import` or as the .pth) or set $" + ENV_DIR)
PRECISIONS = {"fp32": None, "bf16": torch.bfloat16}


def _resolve(weights: str | Path | None, name: str) -> Path | None:
    if weights is not None:
        p = Path(weights)
        return p / f"{name}.safetensors" if p.is_dir() else p
    env = os.environ.get(ENV_DIR)
    if env and (Path(env) / f"{name}.safetensors").is_file():
        return Path(env) / f"{name}.safetensors"
    return None


def loaded_model(name: str, weights: str | Path | None, where: str) -> tuple[torch.nn.Module, Path, str]:
    """(model ``name`` in eval mode with its weights loaded, the weights' path, their sha256): ``weights`` or the
    file in $DISTILL_RAFT_WEIGHTS; ConfigError saying ``where`` to get them when there is neither."""
    model = build(name).eval()
    path = _resolve(weights, name)
    if path is None:
        raise ConfigError(f"{name}: no weights; {where}")
    load_weights(model, path, name)
    return model, path, sha256_file(path)


def weightless_info(cls) -> TeacherInfo:
    """A RAFT-family teacher class's TeacherInfo without loading weights (a meta-device model); available = its
    file is in $DISTILL_RAFT_WEIGHTS."""
    n = sum(p.numel() for p in build(cls.name, "meta").parameters())
    avail = _resolve(None, cls.name) is not None
    return TeacherInfo(cls.name, cls.version, cls.components, cls.extras, n, False, avail, None, "cpu")


class RaftTeacher:
    """RAFT (5,257,536 parameters) optical flow L1 → L2; see the module docstring."""

    name = "raft"
    version = "princeton-vl-raft/1"
    components = ("flow",)
    extras = ("valid",)
    without_weights = "none: docs/teachers_raft.md"  # `distill teachers list`

    def __init__(self, weights: str | Path | None = None, device: str = "cpu", iters: int = 12,
                 padding: str = "kitti", precision: str = "fp32") -> None:
        self.iters = int(iters)
        if self.iters < 1:
            raise ConfigError(f"{self.name}: iters must be ≥ 1 (got {iters})")
        if padding not in ("kitti", "sintel"):
            raise ConfigError(f"{self.name}: padding must be kitti or sintel (got {padding!r})")
        if precision not in PRECISIONS:
            raise ConfigError(f"{self.name}: precision must be fp32 or bf16 (got {precision!r})")
        self.padding, self.precision = padding, precision
        self.model, self.weights_path, self.weights_sha256 = loaded_model(self.name, weights, WHERE)
        self.device = torch.device("cpu")
        self.to(device)

    @classmethod
    def describe(cls) -> TeacherInfo:
        """TeacherInfo without weights (:func:`weightless_info`)."""
        return weightless_info(cls)

    def info(self) -> TeacherInfo:
        n = sum(p.numel() for p in self.model.parameters())
        return TeacherInfo(self.name, self.version, self.components, self.extras, n, True, True, self.weights_sha256,
                           str(self.device))

    def config_hash(self) -> str:
        return config_digest({"name": self.name, "version": self.version, "weights": self.weights_sha256,
                              "iters": self.iters, "padding": self.padding, "precision": self.precision})

    def to(self, device: str) -> RaftTeacher:
        self.device = torch.device(check_device(device))
        self.model.to(self.device)
        return self

    @torch.inference_mode()
    def optical_flow(self, img0: np.ndarray, img1: np.ndarray) -> torch.Tensor:
        """N×H×W×3 uint8 RGB → N×2×H×W flow in px (img0 → img1), on the device."""
        h, w = img0.shape[1:3]
        pads = padding(h, w, self.padding)
        if h + pads[2] + pads[3] < MIN_SIZE or w + pads[0] + pads[1] < MIN_SIZE:
            raise ConfigError(f"{self.name}: images of {h}×{w} are too small; RAFT needs at least "
                              f"{MIN_SIZE - 7}×{MIN_SIZE - 7} px (its coarsest correlation level must be 2 px)")

        def tensor(a: np.ndarray) -> torch.Tensor:
            t = torch.from_numpy(np.ascontiguousarray(a)).to(self.device).permute(0, 3, 1, 2).float()
            return pad(t, pads)

        _, up = self.model(tensor(img0), tensor(img1), iters=self.iters, autocast_dtype=PRECISIONS[self.precision])
        return unpad(up.float(), pads)

    def predict(self, l1: np.ndarray, r1: np.ndarray, l2: np.ndarray, r2: np.ndarray) -> list[Labels]:
        """Label a batch: F1 of (L1[i], L2[i]); each input N×H×W×3 uint8 RGB."""
        n = check_batch(l1, r1, l2, r2)[0]
        flow = self.optical_flow(l1, l2).permute(0, 2, 3, 1).cpu().numpy()
        out = []
        for i in range(n):
            valid = np.isfinite(flow[i]).all(-1)
            out.append(Labels(flow=np.where(valid[..., None], flow[i], 0.0).astype(np.float32),
                              valid={"flow": valid}).validate(self.name))
        return out


class RaftSmallTeacher(RaftTeacher):
    """RAFT-small (990,162 parameters): bottleneck encoders, radius-3 lookup, a 3×3 ConvGRU, 8× bilinear upsampling."""

    name = "raft-small"
    version = "princeton-vl-raft-small/1"
