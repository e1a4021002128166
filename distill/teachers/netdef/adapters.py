"""The four netdef teachers behind distill.teachers.base.Teacher (registered in distill/teachers/registry.py).

    netdef-dispnet-css  DispNetCSSTeacher  D1 (+ occlusion, depth-boundary probabilities)
    netdef-flownet-css  FlowNetCSSTeacher  F1 (+ occlusion, motion-boundary probabilities)
    netdef-occ-fill     OccFillTeacher     D_{1←2} from D2 and F1 (``refine``); cannot label alone
    netdef-sceneflow    SceneFlowTeacher   the paper's ensemble: DispNet-CSS on both pairs, FlowNet-CSS on
                                           L1→L2, occ-fill for D_{1←2}

``weights=`` a safetensors file from ``distill teachers import`` (or a DIR holding the fixed names of
names.NETS; netdef-sceneflow takes the DIR). Without weights, ``$DISTILL_NETDEF_WEIGHTS`` (a DIR) is tried;
failing that, the nets are randomly initialised (seeded) and ``predict`` refuses unless ``allow_random=True``.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import torch

from distill.labels.errors import ConfigError
from distill.labels.schema import Labels
from distill.labels.shard import sha256_file
from distill.teachers.base import TeacherInfo, check_batch, config_digest
from distill.teachers.netdef import deploy, names
from distill.teachers.netdef.importer import build_stack, load_weights

VERSION = "eccv18-css-ft-kitti/1"
ENV_DIR = "DISTILL_NETDEF_WEIGHTS"


def _resolve(weights: str | Path | None, file_name: str) -> Path | None:
    if weights is None:
        env = os.environ.get(ENV_DIR)
        if not env or not (Path(env) / file_name).is_file():
            return None
        weights = env
    p = Path(weights)
    return p / file_name if p.is_dir() else p


class _Net:
    """One stack, its weights state and device; the shared machinery of the single-net teachers."""

    teacher: str = ""
    name: str = ""
    version = VERSION
    components: tuple[str, ...] = ()
    extras: tuple[str, ...] = ()

    def __init__(self, weights: str | Path | None = None, device: str = "cpu", allow_random: bool = False,
                 seed: int = 0) -> None:
        self.allow_random = allow_random
        self.seed = seed
        self.weights_path = _resolve(weights, names.NETS[self.teacher][2])
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed)
            self.model = build_stack(self.teacher).eval()
        self.weights_sha256: str | None = None
        if self.weights_path is not None:
            load_weights(self.model, self.weights_path, self.teacher)
            self.weights_sha256 = sha256_file(self.weights_path)
        self.device = torch.device("cpu")
        self.to(device)

    @classmethod
    def describe(cls) -> TeacherInfo:
        """TeacherInfo without building the weights (a meta-device model); available = in $DISTILL_NETDEF_WEIGHTS."""
        n = sum(p.numel() for p in build_stack(cls.teacher, "meta").parameters())
        avail = _resolve(None, names.NETS[cls.teacher][2]) is not None
        return TeacherInfo(cls.name, cls.version, cls.components, cls.extras, n, False, avail, None, "cpu")

    @property
    def weights_loaded(self) -> bool:
        return self.weights_sha256 is not None

    def parameters(self) -> int:
        return sum(p.numel() for p in self.model.parameters())

    def info(self) -> TeacherInfo:
        return TeacherInfo(self.name, self.version, self.components, self.extras, self.parameters(),
                           self.weights_loaded, self.weights_loaded, self.weights_sha256, str(self.device))

    def config_hash(self) -> str:
        seed = None if self.weights_loaded else self.seed  # random init: the seed decides the weights
        return config_digest({"name": self.name, "version": self.version, "weights": self.weights_sha256,
                              "seed": seed})

    def to(self, device: str) -> _Net:
        self.device = torch.device(device)
        self.model.to(self.device)
        return self

    def _guard(self) -> None:
        if not self.weights_loaded and not self.allow_random:
            raise ConfigError(f"{self.name}: weights not loaded (pass weights=FILE from `distill teachers import`, "
                              f"or set ${ENV_DIR}); refusing to label with random weights unless allow_random=True")


class DispNetCSSTeacher(_Net):
    teacher = name = "netdef-dispnet-css"
    components = ("d1",)
    extras = ("valid", "confidence", "occlusion", "boundary")

    @torch.inference_mode()
    def disparity(self, left: np.ndarray, right: np.ndarray) -> dict[str, torch.Tensor]:
        """N×H×W×3 uint8 pairs → disp N×1×H×W (≤ 0 px, netdef sign), occ, db N×H×W probabilities."""
        size = left.shape[1:3]
        out = self.model(deploy.images_in(left, self.device), deploy.images_in(right, self.device))
        return {"disp": deploy.field_out(out["disp"], size), "occ": deploy.soft_out(out["occ"], size),
                "db": deploy.soft_out(out["db"], size)}

    def predict(self, l1: np.ndarray, r1: np.ndarray, l2: np.ndarray, r2: np.ndarray) -> list[Labels]:
        check_batch(l1, r1, l2, r2)
        self._guard()
        o = {k: v.cpu().numpy() for k, v in self.disparity(l1, r1).items()}
        return [_disp_labels(o["disp"][i, 0], o["occ"][i], o["db"][i]) for i in range(len(l1))]


class FlowNetCSSTeacher(_Net):
    teacher = name = "netdef-flownet-css"
    components = ("flow",)
    extras = ("valid", "confidence", "occlusion", "boundary")

    @torch.inference_mode()
    def optical_flow(self, img0: np.ndarray, img1: np.ndarray) -> dict[str, torch.Tensor]:
        """N×H×W×3 uint8 → flow N×2×H×W px (img0 → img1), occ, mb N×H×W probabilities."""
        size = img0.shape[1:3]
        out = self.model(deploy.images_in(img0, self.device), deploy.images_in(img1, self.device))
        return {"flow": deploy.field_out(out["flow"], size), "occ": deploy.soft_out(out["occ"], size),
                "mb": deploy.soft_out(out["mb"], size)}

    def predict(self, l1: np.ndarray, r1: np.ndarray, l2: np.ndarray, r2: np.ndarray) -> list[Labels]:
        check_batch(l1, r1, l2, r2)
        self._guard()
        o = {k: v.cpu().numpy() for k, v in self.optical_flow(l1, l2).items()}
        return [_flow_labels(o["flow"][i], o["occ"][i], o["mb"][i]) for i in range(len(l1))]


class OccFillTeacher(_Net):
    teacher = name = "netdef-occ-fill"
    components = ("d2",)
    extras = ("valid",)
    # a stage of netdef-sceneflow, registered for its weights and refine(); `distill teachers list` shows this
    cannot_label = "a stage of netdef-sceneflow (refines its D2); label with netdef-sceneflow"

    @torch.inference_mode()
    def refine(self, left: np.ndarray, disp2: torch.Tensor, flow: torch.Tensor, occ: torch.Tensor) -> torch.Tensor:
        """D_{1←2}: left N×H×W×3 uint8 (t1); disp2 N×1×H×W t2 disparity (≤ 0 px, on the t2 grid); flow
        N×2×H×W px t1→t2; occ N×1×H×W hard 0/1 flow occlusion → N×1×H×W (≤ 0 px, on the t1 grid)."""
        size = left.shape[1:3]
        msize = deploy.model_size(*size)
        dev = self.device
        out = self.model(deploy.images_in(left, dev), deploy.field_in(disp2.to(dev), msize),
                         deploy.field_in(flow.to(dev), msize), deploy.mask_in(occ.to(dev), msize))
        return deploy.field_out(out, size)

    def predict(self, l1: np.ndarray, r1: np.ndarray, l2: np.ndarray, r2: np.ndarray) -> list[Labels]:
        raise ConfigError(f"{self.name} cannot label: {self.cannot_label}, or call "
                          "OccFillTeacher.refine(left, disp2, flow, occ) with DispNet-CSS and FlowNet-CSS outputs")


class SceneFlowTeacher:
    """DispNet-CSS(L1, R1) → D1, DispNet-CSS(L2, R2) → D2 (t2 grid), FlowNet-CSS(L1, L2) → F1 and hard occlusion,
    occ-fill(L1, D2, F1, occ) → D_{1←2}; each net's outputs pass through the deployment wrapper at original
    resolution, exactly as the SceneFlow controller chains them. ``weights`` = DIR with the three files."""

    name = "netdef-sceneflow"
    version = VERSION
    components = ("d1", "d2", "flow")
    extras = ("valid", "confidence", "occlusion", "boundary")

    def __init__(self, weights: str | Path | None = None, device: str = "cpu", allow_random: bool = False,
                 seed: int = 0) -> None:
        if weights is not None and not Path(weights).is_dir():
            raise ConfigError(f"netdef-sceneflow --teacher-weights must be a DIR holding "
                              f"{', '.join(v[2] for v in names.NETS.values())}; got {weights}")
        kw = {"weights": weights, "device": device, "allow_random": allow_random}
        self.disp = DispNetCSSTeacher(**kw, seed=seed)
        self.flow = FlowNetCSSTeacher(**kw, seed=seed + 1)
        self.fill = OccFillTeacher(**kw, seed=seed + 2)
        self.nets = (self.disp, self.flow, self.fill)

    @classmethod
    def describe(cls) -> TeacherInfo:
        """TeacherInfo without building the weights; available = all three files in $DISTILL_NETDEF_WEIGHTS."""
        infos = [t.describe() for t in (DispNetCSSTeacher, FlowNetCSSTeacher, OccFillTeacher)]
        return TeacherInfo(cls.name, cls.version, cls.components, cls.extras, sum(i.parameters for i in infos),
                           False, all(i.weights_available for i in infos), None, "cpu")

    def info(self) -> TeacherInfo:
        loaded = all(n.weights_loaded for n in self.nets)
        sha = config_digest({n.name: n.weights_sha256 for n in self.nets}) if loaded else None
        return TeacherInfo(self.name, self.version, self.components, self.extras,
                           sum(n.parameters() for n in self.nets), loaded, loaded, sha, str(self.disp.device))

    def config_hash(self) -> str:
        return config_digest({"name": self.name, "nets": [n.config_hash() for n in self.nets]})

    def to(self, device: str) -> SceneFlowTeacher:
        for n in self.nets:
            n.to(device)
        return self

    def predict(self, l1: np.ndarray, r1: np.ndarray, l2: np.ndarray, r2: np.ndarray) -> list[Labels]:
        n = check_batch(l1, r1, l2, r2)[0]
        for net in self.nets:
            net._guard()
        d = self.disp.disparity(np.concatenate([l1, l2]), np.concatenate([r1, r2]))  # both pairs in one batch
        f = self.flow.optical_flow(l1, l2)
        occ_hard = (f["occ"] > 0.5).float()[:, None]  # occ[0].fwd: the thresholded map the controller passes
        d12 = self.fill.refine(l1, d["disp"][n:], f["flow"], occ_hard).cpu().numpy()
        d, f = {k: v.cpu().numpy() for k, v in d.items()}, {k: v.cpu().numpy() for k, v in f.items()}
        out = []
        for i in range(n):
            a = _disp_labels(d["disp"][i, 0], d["occ"][i], d["db"][i])
            b = _flow_labels(f["flow"][i], f["occ"][i], f["mb"][i])
            d2 = -d12[i, 0]
            out.append(Labels(d1=a.d1, d2=np.maximum(d2, 0).astype(np.float32), flow=b.flow,
                              valid={"d1": a.valid["d1"], "d2": d2 >= 0, "flow": b.valid["flow"]},
                              confidence={**a.confidence, **b.confidence}, extras={**a.extras, **b.extras}))
        return out


def _disp_labels(disp: np.ndarray, occ: np.ndarray, db: np.ndarray) -> Labels:
    """netdef disparity (≤ 0) → positive px; a positive netdef value (a match to the wrong side) is invalid."""
    d1 = -disp
    return Labels(d1=np.maximum(d1, 0).astype(np.float32), valid={"d1": d1 >= 0},
                  confidence={"d1": (1 - occ).astype(np.float32)},
                  extras={"occlusion_d1": occ.astype(np.float32), "boundary_d1": db.astype(np.float32)})


def _flow_labels(flow: np.ndarray, occ: np.ndarray, mb: np.ndarray) -> Labels:
    return Labels(flow=np.ascontiguousarray(flow.transpose(1, 2, 0)).astype(np.float32),
                  valid={"flow": np.isfinite(flow).all(0)}, confidence={"flow": (1 - occ).astype(np.float32)},
                  extras={"occlusion_flow": occ.astype(np.float32), "boundary_flow": mb.astype(np.float32)})
