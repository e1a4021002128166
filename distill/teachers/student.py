"""A trained DWARF as a teacher: a student checkpoint, or a shipped pre-trained student, labels D1, F1 and D2.

    distill generate --teacher distill.teachers.student:StudentTeacher --teacher-weights RUN/stage1_gt.pt ...
    distill generate --teacher distill.teachers.student:StudentTeacher --teacher-option weights=tiny-synth320-long

The paper's teachers learned on FlyingThings3D and label KITTI; a student pre-trained on a synthetic tree of its own
(distill/student/pretrained/) labels another tree the same way. Its labels are dense: valid wherever the network's
value is finite and its disparities are not negative, without confidence (the network gives none;
``Labels.confidence_of`` reads it as 1 where valid). It labels at the student's trained scale (``--teacher-option
scale=auto``, the default: the images resized to the size the student learned at, its outputs resized back and
rescaled, distill.student.inference.predict_pair) or at the tree's size (``scale=native``); a student that records no
scale labels at the tree's size either way. It lives here, above distill/teachers/ and distill/training/, because it
is both: a Teacher built from a student.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from distill.labels.errors import ConfigError
from distill.labels.schema import Labels
from distill.labels.shard import sha256_file
from distill.teachers.base import TeacherInfo, check_batch, check_device, config_digest


def resolve_weights(weights: str | Path | None) -> tuple[Path, str]:
    """(path, sha256) of a shipped student's name (its sha256 checked against its record) or of a checkpoint
    file's path (distill.student.pretrained.resolve_checkpoint); ConfigError / DataError else."""
    from distill.student.pretrained import known, resolve_checkpoint

    if weights is None or str(weights) == "":
        raise ConfigError("teacher student: needs weights= a student checkpoint (.pt) or a shipped student "
                          f"({known()})")
    path = resolve_checkpoint(weights, "teacher student weights=")
    return path, sha256_file(path)


class StudentTeacher:
    """DWARF → Labels. ``predict`` takes N×H×W×3 uint8 RGB batches (L1, R1, L2, R2) and returns N ``Labels``."""

    name = "student"
    version = "1.0"
    components = ("d1", "d2", "flow")

    def __init__(self, weights: str | Path | None = None, device: str = "cpu", scale: str = "auto") -> None:
        from distill.student.checkpoint import load_checkpoint
        from distill.student.scale import check_scale

        self.scale = check_scale(str(scale))
        self.weights_path, self.weights_sha256 = resolve_weights(weights)
        self.model, _ = load_checkpoint(self.weights_path, map_location="cpu")
        self.model.eval()
        self.device = "cpu"
        self.to(device)

    @classmethod
    def describe(cls) -> TeacherInfo:
        """What ``distill teachers list`` shows: the teacher with the demo's shipped student as its weights."""
        from distill.student.pretrained import DEFAULT

        return cls(DEFAULT).info()

    def info(self) -> TeacherInfo:
        n = sum(p.numel() for p in self.model.parameters())
        return TeacherInfo(self.name, self.version, self.components, ("valid",), n, True, True,
                           self.weights_sha256, self.device)

    def config_hash(self) -> str:
        """The labels' identity: name, version and weights, plus ``scale: native`` for a student with a recorded
        scale run at the tree's size. Without it (scale=auto) the hash is the one of a tree at the student's own
        size, where both modes give the same labels (the committed results' label stores)."""
        cfg = {"name": self.name, "version": self.version, "weights": self.weights_sha256}
        if self.scale == "native" and getattr(self.model, "trained_scale", None) is not None:
            cfg["scale"] = "native"
        return config_digest(cfg)

    def to(self, device: str) -> StudentTeacher:
        self.device = check_device(device)
        self.model.to(self.device)
        return self

    def predict(self, l1: np.ndarray, r1: np.ndarray, l2: np.ndarray, r2: np.ndarray) -> list[Labels]:
        """Label a batch: each input N×H×W×3 uint8 RGB; N Labels of D1, D2 (t+1 on the L1 grid) and F1, in px."""
        from distill.student.inference import predict_pair

        n, _, _ = check_batch(l1, r1, l2, r2)
        return [self._labels(predict_pair(self.model, l1[i], r1[i], l2[i], r2[i], scale=self.scale))
                for i in range(n)]

    def _labels(self, out: dict[str, np.ndarray]) -> Labels:
        valid = {"d1": np.isfinite(out["d1"]) & (out["d1"] >= 0), "d2": np.isfinite(out["d2"]) & (out["d2"] >= 0),
                 "flow": np.isfinite(out["flow"]).all(axis=-1)}
        flow = np.where(valid["flow"][..., None], out["flow"], 0.0).astype(np.float32)
        return Labels(d1=np.where(valid["d1"], out["d1"], 0.0).astype(np.float32),
                      d2=np.where(valid["d2"], out["d2"], 0.0).astype(np.float32),
                      flow=flow, valid=valid).validate(self.name)
