"""``raft-stereo`` and ``raft-stereo-realtime``: D1 and D2 from RAFT-Stereo on the rectified pairs, F1 from a flow
teacher (docs/teachers_raft.md).

Per sample (docs/design.md conventions, positive px on the L1 grid):
    D1 = −x-flow of RAFT-Stereo(L1, R1) (upstream predicts the left → right x-displacement, the negative
         disparity); its right-view twin d_R = RAFT-Stereo(flip R1, flip L1) flipped back (mirroring a rectified
         pair swaps the views' roles). Valid where finite, ≥ 0 and the left-right check
         |D1(x) − d_R(x − D1(x))| ≤ ``lr_max_diff`` px passes; confidence exp(−½ (e / lr_max_diff)²), 0 where invalid
         (distill.teachers.opencv_stereo.lr_check).
    F1 = the flow teacher's flow(L1 → L2) (``flow=``, a registered name or module:Class; opencv-flow by default),
         with its validity and confidence.
    D2 = the same stereo of (L2, R2), backward-warped to the L1 grid through F1 as flow-stereo does.

Options: ``weights`` (an imported safetensors file, the released ``.pth``, or a folder holding
``<name>.safetensors``; else ``$DISTILL_RAFT_WEIGHTS``), ``iters`` (32 for raft-stereo and 7 for the realtime model,
upstream's evaluation settings), ``precision`` (``fp32`` or ``bf16`` autocast of encoders and GRUs; the correlation
stays fp32), ``lr_max_diff``, ``d2_min_weight``, ``flow`` and the flow teacher's own options as ``flow.KEY=VALUE``
(``flow.weights=FILE`` for ``flow=raft``; distill.teachers.nested). Inputs are replicate-padded to multiples of 32
(split floor/ceil, upstream's evaluation padding) and the output cropped back.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
import torch.nn.functional as F

from distill.labels.errors import ConfigError
from distill.labels.schema import Labels
from distill.teachers.base import TeacherInfo, check_batch, check_device, config_digest
from distill.teachers.flow_stereo import flow_teacher, scene_labels
from distill.teachers.nested import TeacherSpec
from distill.teachers.opencv_stereo import lr_check
from distill.teachers.raft.model import unpad
from distill.teachers.raft.stereo_model import STEREO_ARCHS, min_width, stereo_padding
from distill.teachers.raft.teacher import ENV_DIR, PRECISIONS, loaded_model, weightless_info

WHERE = ("get the released checkpoints with princeton-vl/RAFT-Stereo's download_models.sh (models.zip: "
         "raftstereo-sceneflow, raftstereo-middlebury, raftstereo-eth3d, raftstereo-realtime .pth), then pass "
         "--teacher-weights FILE (after `distill teachers import` or as the .pth) or set $" + ENV_DIR)


class RaftStereoTeacher:
    """RAFT-Stereo (11,116,176 parameters; disparity at 1/4, three GRU levels); see the module docstring."""

    name = "raft-stereo"
    version = "princeton-vl-raft-stereo/1"
    components = ("d1", "d2", "flow")
    extras = ("valid", "confidence")
    without_weights = "none: docs/teachers_raft.md"  # `distill teachers list`
    nested_teachers = ("flow",)

    def __init__(self, weights: str | Path | None = None, device: str = "cpu", iters: int | None = None,
                 precision: str = "fp32", flow: str | TeacherSpec = "opencv-flow", lr_max_diff: float = 1.0,
                 d2_min_weight: float = 0.75) -> None:
        self.iters = STEREO_ARCHS[self.name].default_iters if iters is None else int(iters)
        if self.iters < 1:
            raise ConfigError(f"{self.name}: iters must be ≥ 1 (got {iters})")
        if precision not in PRECISIONS:
            raise ConfigError(f"{self.name}: precision must be fp32 or bf16 (got {precision!r})")
        self.precision, self.lr_max_diff, self.d2_min_weight = precision, float(lr_max_diff), float(d2_min_weight)
        if self.lr_max_diff <= 0:
            raise ConfigError(f"{self.name}: lr_max_diff must be > 0 px (got {lr_max_diff})")
        self.model, self.weights_path, self.weights_sha256 = loaded_model(self.name, weights, WHERE)
        self.flow = flow_teacher(flow, device)
        self.device = torch.device("cpu")
        self.to(device)

    @classmethod
    def describe(cls) -> TeacherInfo:
        """TeacherInfo without weights (distill.teachers.raft.teacher.weightless_info)."""
        return weightless_info(cls)

    def info(self) -> TeacherInfo:
        """This model's parameters (the flow teacher's are its own); the version names the flow teacher."""
        n = sum(p.numel() for p in self.model.parameters())
        f = self.flow.info()
        return TeacherInfo(self.name, f"{self.version}+{f.name}@{f.version}", self.components, self.extras, n, True,
                           True, self.weights_sha256, str(self.device))

    def config_hash(self) -> str:
        f = self.flow.info()
        return config_digest({"name": self.name, "version": self.version, "weights": self.weights_sha256,
                              "iters": self.iters, "precision": self.precision, "lr_max_diff": self.lr_max_diff,
                              "d2_min_weight": self.d2_min_weight,
                              "flow": [f.name, f.version, self.flow.config_hash()]})

    def to(self, device: str) -> RaftStereoTeacher:
        self.device = torch.device(check_device(device))
        self.model.to(self.device)
        self.flow.to(str(self.device))
        return self

    @torch.inference_mode()
    def disparity(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """N×H×W×3 uint8 RGB rectified pairs → N×H×W float32 disparity of the left view in px (positive)."""
        h, w = left.shape[1:3]
        pads = stereo_padding(h, w)
        if w + pads[0] + pads[1] < min_width(self.name):
            raise ConfigError(f"{self.name}: images {w} px wide are too narrow; it needs at least "
                              f"{min_width(self.name) - 31} px (its coarsest correlation level must be 2 px)")

        def tensor(a: np.ndarray) -> torch.Tensor:
            t = torch.from_numpy(np.ascontiguousarray(a)).to(self.device).permute(0, 3, 1, 2).float()
            return F.pad(t, list(pads), mode="replicate")

        _, up = self.model(tensor(left), tensor(right), iters=self.iters, autocast_dtype=PRECISIONS[self.precision])
        return (-unpad(up.float(), pads)[:, 0]).cpu().numpy()

    def stereo(self, left: np.ndarray, right: np.ndarray) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Per pair (D H×W float32 px, valid H×W bool, confidence H×W float32) with the left-right check."""
        n = len(left)
        flip = np.ascontiguousarray
        both = self.disparity(np.concatenate([left, flip(right[:, :, ::-1])]),
                              np.concatenate([right, flip(left[:, :, ::-1])]))
        out = []
        for d, d_r in zip(both[:n], both[n:, :, ::-1], strict=True):
            has, has_r = np.isfinite(d) & (d >= 0), np.isfinite(d_r) & (d_r >= 0)
            valid, conf = lr_check(np.where(has, d, 0.0), has, np.where(has_r, d_r, 0.0), has_r, self.lr_max_diff)
            out.append((np.where(valid, d, 0.0).astype(np.float32), valid, conf))
        return out

    def predict(self, l1: np.ndarray, r1: np.ndarray, l2: np.ndarray, r2: np.ndarray) -> list[Labels]:
        """Label a batch: each input N×H×W×3 uint8 RGB; N Labels (d1, d2, flow, valid, confidence)."""
        n = check_batch(l1, r1, l2, r2)[0]
        s = self.stereo(np.concatenate([l1, l2]), np.concatenate([r1, r2]))
        f1 = self.flow.predict(l1, l1, l2, l2)
        return [scene_labels(s[i], s[n + i], f1[i], self.d2_min_weight, self.name) for i in range(n)]


class RaftStereoRealtimeTeacher(RaftStereoTeacher):
    """RAFT-Stereo realtime (9,865,568 parameters, of which the two GRU levels use 8,077,152): shared backbone,
    disparity at 1/8, slow-fast GRUs."""

    name = "raft-stereo-realtime"
    version = "princeton-vl-raft-stereo-realtime/1"
