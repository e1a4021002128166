"""Parameters and FLOPs of a DWARF variant (``distill student info``).

FLOPs of convs / transposed convs / matmuls come from ``torch.utils.flop_counter.FlopCounterMode`` (2 per MAC).
It does not see the correlation layers (elementwise multiply + reduce, not matmul), ``grid_sample`` warping,
LeakyReLU, concatenation or the final resize; the correlations are counted analytically here (2 FLOPs per
channel per displacement per pixel: multiply + add). Warping and activations are left out (a few MFLOPs).
"""

from __future__ import annotations

import torch
from torch.utils.flop_counter import FlopCounterMode

from distill.student.backend import REFERENCE
from distill.student.config import DwarfConfig
from distill.student.model import LEVELS
from distill.student.variants import build_student


def correlation_flops(config: DwarfConfig, height: int, width: int, batch: int = 1) -> int:
    """Analytic FLOPs of every correlation volume of one forward pass at input size height×width."""
    n1 = 2 * config.radius + 1
    total = 0
    for k in LEVELS:
        px = batch * (height >> k) * (width >> k)
        ch = config.enc_channels[k - 1]
        total += 2 * px * n1 * ch * 2  # two 1D volumes
        total += 2 * px * n1 * n1 * ch  # 2D flow volume
        if config.corr3d:
            total += 2 * px * n1 * n1 * (2 * config.rz + 1) * n1  # 2D over the n1-channel 1D volumes
    return total


def params_by_part(model) -> dict[str, int]:
    """Parameters of the encoder, each level's estimator (with its upsampling) and the refinement nets."""
    parts = {"encoder": model.encoder}
    parts.update({f"level{k}": model.estimators[str(k)] for k in LEVELS})
    if model.refiners is not None:
        parts["refine"] = model.refiners
    return {name: sum(p.numel() for p in m.parameters()) for name, m in parts.items()}


def student_info(variant: str = "full", size: tuple[int, int] = (384, 1280), batch: int = 1) -> dict:
    """dict(variant, size (H, W), params, params_by_part, flops_counted, flops_correlation, flops_total, config)."""
    h, w = size
    if h % 64 or w % 64 or h <= 0 or w <= 0:
        from distill.labels.errors import ConfigError

        raise ConfigError(f"--size must be positive multiples of 64 (HxW), got {h}x{w}")
    # the network's FLOPs, not an implementation's: the reference backend with `shift` (the `band` correlation's
    # matmuls would be counted with their padding waste on top of the analytic correlation FLOPs; the fused
    # upsampling pads its outputs)
    model = build_student(variant, corr_impl="shift").eval()
    model.backend = REFERENCE
    by_part = params_by_part(model)
    x = torch.zeros(batch, 3, h, w)
    with torch.inference_mode(), FlopCounterMode(display=False) as fc:
        model(x, x, x, x)
    counted = int(fc.get_total_flops())
    corr = correlation_flops(model.config, h, w, batch)
    return {
        "variant": variant,
        "size": [h, w],
        "batch": batch,
        "params": sum(p.numel() for p in model.parameters()),
        "params_by_part": by_part,
        "flops_counted": counted,
        "flops_correlation": corr,
        "flops_total": counted + corr,
        "config": {**model.config.to_dict(), "corr_impl": None},  # the variant's config (default impl)
    }
