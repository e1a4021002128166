"""DWARF's training loss, as the official code builds it (docs/training.md).

Per pixel: ε1·|ΔD1| + ε2·|ΔD2| + ε3·(|Δu| + |Δv|), in model units (/20, negative disparities,
``distill.student.to_model_units``), masked by label validity (``[train] proxy_weight = "confidence"``: times
each pixel's confidence in [0, 1], :func:`weights4`), **summed over pixels**, averaged over
the batch, times α_k per pyramid level; plus γ·Σθ² over every trainable tensor (biases included).

KITTI form: every level's prediction bilinearly upsampled to the crop, only α2 = 0.001 non-zero.
FlyingThings3D form: the target AREA-downsampled to each level's size, α = 0.005 … 0.32, no mask.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from distill.student import resize_bilinear_tf1, to_model_units

# α for levels k = 0..6; predictions arrive finest (level 2) first
ALPHA_FT3D = (0.0, 0.0, 0.005, 0.01, 0.02, 0.08, 0.32)
ALPHA_KITTI = (0.0, 0.0, 0.001, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class LossConfig:
    form: str = "kitti"  # "kitti" | "ft3d"
    eps_d1: float = 1.0
    eps_d2: float = 1.0
    eps_flow: float = 0.5  # the code's optical_flow_weight (paper ε3)
    weight_decay: float = 4e-4  # γ

    @property
    def alpha(self) -> tuple[float, ...]:
        return ALPHA_KITTI if self.form == "kitti" else ALPHA_FT3D


def targets(d1: torch.Tensor, d2: torch.Tensor, flow: torch.Tensor) -> torch.Tensor:
    """B×4×H×W model-unit target from positive px B×1×H×W, B×1×H×W, B×2×H×W (NaN → 0 as the code)."""
    return torch.nan_to_num(to_model_units(d1, d2, flow), nan=0.0)


def _weights(cfg: LossConfig, device, dtype) -> torch.Tensor:
    return torch.tensor([cfg.eps_d1, cfg.eps_d2, cfg.eps_flow, cfg.eps_flow], device=device, dtype=dtype)


def masked_l1(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor | None, w: torch.Tensor) -> torch.Tensor:
    """Σ_pixels Σ_c w_c·m_c·|pred − target|, averaged over the batch. pred/target B×4×h×w, mask B×4×h×w."""
    err = (pred - target).abs() * w.view(1, 4, 1, 1)
    if mask is not None:
        err = err * mask
    return err.sum(dim=(1, 2, 3)).mean()


def kitti_loss(preds: list[torch.Tensor], target: torch.Tensor, mask: torch.Tensor, cfg: LossConfig) -> dict:
    """KITTI form. preds: pyramid of B×4×h×w (level 2 first); target, mask: B×4×H×W at crop size."""
    size = target.shape[-2:]
    w = _weights(cfg, target.device, target.dtype)
    terms = {}
    for i, p in enumerate(preds):
        alpha = cfg.alpha[i + 2]
        if alpha == 0.0:
            continue  # the official graph multiplies by 0; skipping is the same value and gradient
        up = resize_bilinear_tf1(p, tuple(size))  # tf.image.resize_bilinear (TF1 legacy), no value rescaling
        terms[f"level{i + 2}"] = alpha * masked_l1(up, target, mask, w)
    return terms


def ft3d_loss(preds: list[torch.Tensor], target: torch.Tensor, cfg: LossConfig) -> dict:
    """FlyingThings3D form: target AREA-resized to each level (values not divided by 2^k), no mask."""
    w = _weights(cfg, target.device, target.dtype)
    terms = {}
    for i, p in enumerate(preds):
        alpha = cfg.alpha[i + 2]
        if alpha == 0.0:
            continue
        t = F.interpolate(target, size=p.shape[-2:], mode="area")
        terms[f"level{i + 2}"] = alpha * masked_l1(p, t, None, w)
    return terms


def weight_decay(model: torch.nn.Module, gamma: float) -> torch.Tensor:
    """γ·Σθ² over every trainable parameter (the code's regularization_term; not Adam's decoupled decay)."""
    return gamma * sum((p.float() ** 2).sum() for p in model.parameters() if p.requires_grad)


def total_loss(model, preds, target, mask, cfg: LossConfig) -> tuple[torch.Tensor, dict[str, float]]:
    """(scalar loss, logged parts) for one batch; ``mask`` is ignored by the FT3D form."""
    terms = kitti_loss(preds, target, mask, cfg) if cfg.form == "kitti" else ft3d_loss(preds, target, cfg)
    data = sum(terms.values())
    reg = weight_decay(model, cfg.weight_decay)
    logs = {k: float(v.detach()) for k, v in terms.items()}
    logs.update(data=float(data.detach()), weight_decay=float(reg.detach()))
    return data + reg, logs


def masks4(valid_d1: torch.Tensor, valid_d2: torch.Tensor, valid_flow: torch.Tensor) -> torch.Tensor:
    """B×4×H×W float mask [d1, d2, flow, flow] from B×1×H×W masks (bool or fractional)."""
    return torch.cat([valid_d1, valid_d2, valid_flow, valid_flow], dim=1).to(torch.float32).gt(0).float()


def weights4(mask: torch.Tensor, conf_d1: torch.Tensor, conf_d2: torch.Tensor, conf_flow: torch.Tensor) -> torch.Tensor:
    """B×4×H×W per-pixel loss weights: the :func:`masks4` mask times the B×1×H×W confidences in [0, 1]
    [d1, d2, flow, flow]; all-ones confidences give the mask exactly."""
    return mask * torch.cat([conf_d1, conf_d2, conf_flow, conf_flow], dim=1).to(mask.dtype)
