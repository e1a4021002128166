"""DWARF's output layout and units: B×4×h×w [D1, D2, u, v] in full-resolution px / scale, disparities negative.

Nothing else in the project sees these units: ``to_model_units`` / ``from_model_units`` convert from / to the
project's positive-pixel convention (docs/design.md); ``split_sf`` names the channels inside the model.
"""

from __future__ import annotations

import torch

from distill.student.config import DwarfConfig

SF_CHANNELS = (1, 1, 2)  # channels of [D1, D2, flow (u, v)] in a scene-flow tensor


def split_sf(sf: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """B×4×h×w [D1, D2, u, v] -> (d1 B×1×h×w, d2 B×1×h×w, flow B×2×h×w), views of sf."""
    d1, d2, flow = sf.split(SF_CHANNELS, 1)
    return d1, d2, flow


def to_model_units(d1: torch.Tensor, d2: torch.Tensor, flow: torch.Tensor,
                   scale: float = DwarfConfig.scale) -> torch.Tensor:
    """Positive-px targets (B×1×H×W, B×1×H×W, B×2×H×W) -> B×4×H×W [−D1, −D2, u, v] / scale (the config's
    default, 20, is every shipped variant's)."""
    return torch.cat((-d1, -d2, flow), 1) / scale


def from_model_units(pred: torch.Tensor, out_size: tuple[int, int] | None = None,
                     scale: float = DwarfConfig.scale) -> dict[str, torch.Tensor]:
    """B×4×h×w model-unit prediction -> dict d1, d2 (B×1×H×W), flow (B×2×H×W) in positive px at out_size.

    Values are × scale only (they are already full-resolution px); resizing is TF1 ``resize_bilinear``
    (align_corners=False, legacy mapping src = dst·in/out), as the official test code. No clipping here.
    """
    px = pred * scale
    if out_size is not None and tuple(out_size) != tuple(px.shape[-2:]):
        px = resize_bilinear_tf1(px, out_size)
    d1, d2, flow = split_sf(px)
    return {"d1": -d1, "d2": -d2, "flow": flow}


def resize_bilinear_tf1(x: torch.Tensor, size: tuple[int, int]) -> torch.Tensor:
    """TF1 legacy bilinear resize of B×C×h×w to size=(H, W): src = dst·(in/out), clamped at the last pixel."""

    def axis(n_in: int, n_out: int):
        src = torch.arange(n_out, device=x.device, dtype=torch.float32) * (n_in / n_out)
        i0 = src.floor().long().clamp(max=n_in - 1)
        i1 = (i0 + 1).clamp(max=n_in - 1)
        return i0, i1, (src - i0.float()).to(x.dtype)

    y0, y1, wy = axis(x.shape[-2], size[0])
    x0, x1, wx = axis(x.shape[-1], size[1])
    rows = x[..., y0, :] * (1 - wy)[:, None] + x[..., y1, :] * wy[:, None]
    return rows[..., x0] * (1 - wx) + rows[..., x1] * wx
