"""``flow-stereo``: stereo from a flow teacher. D = −u of the flow teacher run on the rectified pair (left → right).

Per sample (docs/design.md conventions, all on the L1 grid, positive px):
    D1 = −u of flow(L1 → R1); its right-view twin d_R = +u of flow(R1 → L1).
         valid where the flow is valid, D1 ≥ 0, |v| ≤ ``v_max`` px and the left-right check
         |D1(x) − d_R(x − D1(x))| ≤ ``lr_max_diff`` px passes (distill.teachers.opencv_stereo.lr_check).
    F1 = flow(L1 → L2), with the flow teacher's validity and confidence.
    D2 = the same stereo of (L2, R2), backward-warped to the L1 grid through F1 as the opencv teacher does
         (distill.teachers.warp.backward_warp over LR-valid taps); valid where F1 is valid and enough taps are.
Confidence in [0, 1], 0 where invalid: exp(−½ (e / lr_max_diff)²) · exp(−½ (v / v_max)²) for D, with e the LR
disagreement and v the vertical flow of the rectified pair (0 for a perfect match); the flow teacher's own for F1;
for D2 the warped D confidence times F1's. The flow teacher (``flow=``, a registered name or module:Class) must
label the flow component; it is run as ``predict(a, a, b, b)`` for the flow a → b. Its options are
``flow.KEY=VALUE`` (``flow.iters=12``, ``flow.weights=FILE``; distill.teachers.nested) and reach the config hash
through its own config hash.
"""

from __future__ import annotations

import numpy as np

from distill.labels.errors import ConfigError
from distill.labels.schema import Labels
from distill.teachers.base import TeacherInfo, check_batch, config_digest, inference_mode
from distill.teachers.nested import TeacherSpec
from distill.teachers.opencv_stereo import lr_check
from distill.teachers.registry import build_inner
from distill.teachers.warp import backward_warp


def flow_teacher(flow: str | TeacherSpec, device: str, option: str = "flow"):
    """The flow teacher ``flow`` (a name, or a TeacherSpec with its options) on ``device``; ConfigError naming the
    option that chose it when it is a FileSource or labels no flow."""
    from distill.teachers.base import reads_files

    teacher = build_inner(flow, device, option)
    if reads_files(teacher) or "flow" not in teacher.components:
        where = flow.option if isinstance(flow, TeacherSpec) else option
        raise ConfigError(f"--teacher-option {where}={flow}: not a teacher that predicts flow")
    return teacher


class FlowStereoTeacher:
    """D1, D2 from a flow teacher on the stereo pairs, F1 from the same teacher; see the module docstring."""

    name = "flow-stereo"
    version = "1.0"
    components = ("d1", "d2", "flow")
    nested_teachers = ("flow",)

    def __init__(self, flow: str | TeacherSpec = "opencv-flow", device: str = "cpu", lr_max_diff: float = 1.0,
                 v_max: float = 1.0, d2_min_weight: float = 0.75) -> None:
        self.flow_name = str(flow)
        self.lr_max_diff, self.v_max, self.d2_min_weight = float(lr_max_diff), float(v_max), float(d2_min_weight)
        if self.lr_max_diff <= 0 or self.v_max <= 0:
            raise ConfigError("flow-stereo: lr_max_diff and v_max must be > 0 px")
        self.flow = flow_teacher(flow, device)

    @property
    def device(self) -> str:
        return str(self.flow.info().device)

    def info(self) -> TeacherInfo:
        f = self.flow.info()
        return TeacherInfo(self.name, f"{self.version}+{f.name}@{f.version}", self.components, ("valid", "confidence"),
                           f.parameters, f.weights_loaded, f.weights_available, f.weights_sha256, f.device)

    def config_hash(self) -> str:
        f = self.flow.info()
        return config_digest({"flow": [f.name, f.version, self.flow.config_hash()], "lr_max_diff": self.lr_max_diff,
                              "v_max": self.v_max, "d2_min_weight": self.d2_min_weight})

    def to(self, device: str) -> FlowStereoTeacher:
        self.flow.to(device)
        return self

    def _flows(self, a: np.ndarray, b: np.ndarray) -> list[Labels]:
        return self.flow.predict(a, a, b, b)

    def stereo(self, fwd: Labels, bwd: Labels) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(D H×W float32 px, valid H×W bool, confidence H×W float32) from flow(left → right) and flow(right → left)."""
        d, d_r = -fwd.flow[..., 0], bwd.flow[..., 0]
        v = np.abs(fwd.flow[..., 1])
        has = fwd.valid["flow"] & (d >= 0) & (v <= self.v_max)
        has_r = bwd.valid["flow"] & (d_r >= 0)
        valid, conf = lr_check(d, has, d_r, has_r, self.lr_max_diff)
        conf = np.where(valid, conf * np.exp(-0.5 * (v / self.v_max) ** 2), 0.0).astype(np.float32)
        return np.where(valid, d, 0.0).astype(np.float32), valid, conf

    def predict(self, l1: np.ndarray, r1: np.ndarray, l2: np.ndarray, r2: np.ndarray) -> list[Labels]:
        """Label a batch: each input N×H×W×3 uint8 RGB; N Labels (d1, d2, flow, valid, confidence)."""
        n, _, _ = check_batch(l1, r1, l2, r2)
        with inference_mode():
            lr1, rl1, lr2, rl2, f1 = (self._flows(a, b) for a, b in ((l1, r1), (r1, l1), (l2, r2), (r2, l2), (l1, l2)))
        return [self._labels(lr1[i], rl1[i], lr2[i], rl2[i], f1[i]) for i in range(n)]

    def _labels(self, lr1: Labels, rl1: Labels, lr2: Labels, rl2: Labels, f1: Labels) -> Labels:
        return scene_labels(self.stereo(lr1, rl1), self.stereo(lr2, rl2), f1, self.d2_min_weight, self.name)


def scene_labels(stereo1: tuple[np.ndarray, np.ndarray, np.ndarray], stereo2: tuple[np.ndarray, np.ndarray, np.ndarray],
                 f1: Labels, d2_min_weight: float, teacher: str) -> Labels:
    """Labels of one sample from (D, valid, confidence) of each stereo pair (H×W, on its own left grid) and F1's
    Labels: D2 is the second pair's D backward-warped through F1 over its valid taps (kept where their weight is
    ≥ ``d2_min_weight`` and F1 is valid), its confidence the warped D confidence times F1's."""
    d1, v1, c1 = stereo1
    d2_t2, v2_t2, c2_t2 = stereo2
    flow, vf = f1.flow, f1.valid["flow"]
    cf = f1.confidence.get("flow", vf.astype(np.float32))
    d2, ok2 = backward_warp(d2_t2, flow, valid=v2_t2, min_weight=d2_min_weight)
    c2_w, _ = backward_warp(c2_t2, flow)
    v2 = ok2 & vf
    c2 = np.where(v2, np.clip(c2_w, 0.0, 1.0) * cf, 0.0).astype(np.float32)
    return Labels(d1=d1, d2=np.where(v2, d2, 0.0).astype(np.float32),
                  flow=np.where(vf[..., None], flow, 0.0).astype(np.float32),
                  valid={"d1": v1, "d2": v2, "flow": vf},
                  confidence={"d1": c1, "d2": c2, "flow": np.where(vf, cf, 0.0).astype(np.float32)},
                  ).validate(teacher)
