"""DWARF (Aleotti et al., AAAI 2020) as its official code builds it (docs/student.md, forward pass).

Model units live only in this file: outputs are [D1, D12, u, v] in full-resolution px / 20 with NEGATIVE
disparities. ``to_model_units`` / ``from_model_units`` / ``DWARF.predict`` convert from / to the project's
positive-pixel convention (docs/design.md).
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import nn

from students.dwarf.corr import corr1d, corr2d, corr3d
from students.dwarf.encoder import Encoder
from students.dwarf.estimator import Estimator
from students.dwarf.refine import ContextNet
from students.dwarf.variants import DwarfConfig
from students.dwarf.warp import warp_backward, warp_horizontal

LEVELS = (6, 5, 4, 3, 2)  # decoder levels, coarse to fine
SCALE = 20.0


class DWARF(nn.Module):
    """forward(l1, r1, l2, r2: B×3×H×W float in [0, 1], H and W multiples of 64)
    -> [sf2, sf3, sf4, sf5, sf6]: B×4×H/2^k×W/2^k in model units, finest (level 2, refined) first."""

    def __init__(self, config: DwarfConfig) -> None:
        super().__init__()
        self.config = c = config
        self.encoder = Encoder(c.enc_channels)
        nd1 = 2 * c.radius + 1
        n_corr = 2 * nd1 + nd1 * nd1 + (nd1 * nd1 * (2 * c.rz + 1) if c.corr3d else 0)
        self.corr_channels = n_corr
        self.estimators = nn.ModuleDict()
        for k in LEVELS:
            cin = n_corr if k == 6 else n_corr + c.enc_channels[k - 1] + 8
            self.estimators[str(k)] = Estimator(cin, c.est_channels, c.head_channels, c.dense, upsample=k > 2)
        if c.refine:
            zc = self.estimators["2"].zeta_channels
            outs = (("d1", 1), ("d12", 1), ("flow", 2))
            self.refiners = nn.ModuleDict(
                {n: ContextNet(zc, o, c.refine_channels, c.refine_dilations) for n, o in outs}
            )
        else:
            self.refiners = None
        self.fused = True  # students.dwarf.fused evaluation of the heads (not state: checkpoints are unaffected)
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Xavier-uniform weights, zero biases (slim defaults)."""
        for m in self.modules():
            if isinstance(m, nn.Conv2d | nn.ConvTranspose2d):
                nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)

    def volume(self, f1, r1, l2, r2) -> torch.Tensor:
        """[C_D1, C_D2, C_3D, C_F], each LeakyReLU(0.1)'d; B×corr_channels×h×w."""
        c = self.config
        act = nn.functional.leaky_relu
        c_d1 = act(corr1d(f1, r1, c.radius, c.corr_impl), 0.1)
        c_d2 = act(corr1d(l2, r2, c.radius, c.corr_impl), 0.1)
        c_f = act(corr2d(f1, l2, c.radius, c.corr_impl), 0.1)
        if not c.corr3d:
            return torch.cat((c_d1, c_d2, c_f), 1)
        c_3d = act(corr3d(c_d1, c_d2, c.radius, c.rz, c.corr_impl), 0.1)
        return torch.cat((c_d1, c_d2, c_3d, c_f), 1)

    def forward(self, l1, r1, l2, r2) -> list[torch.Tensor]:
        b, _, h, w = l1.shape
        if h % 64 or w % 64:
            raise ValueError(f"DWARF needs H and W divisible by 64, got {h}×{w} (use predict(), which pads)")
        # one pass, shared weights; channels_last throughout: oneDNN's 3x3 convs run 1.2-1.5x faster on it than
        # on NCHW (docs/student.md), and the band correlation needs no permute copy
        feats = self.encoder(torch.cat((l1, r1, l2, r2), 0).contiguous(memory_format=torch.channels_last))
        pyr = {k: feats[k].split(b, 0) for k in LEVELS}
        outs: list[torch.Tensor] = []
        up = None
        for k in LEVELS:
            f1, fr1, fl2, fr2 = pyr[k]
            if k == 6:
                x = self.volume(f1, fr1, fl2, fr2)
            else:
                sf_up, feat_up = up
                m = sf_up * (self.config.scale / 2**k)  # model units -> px at level k
                fr1 = warp_horizontal(fr1, m[:, 0:1])
                fl2 = warp_backward(fl2, m[:, 2:4])
                fr2 = warp_backward(fr2, m[:, 2:4] + F.pad(m[:, 1:2], (0, 0, 0, 0, 0, 1)))
                # the 4-channel upsampled maps come out of transposed convs on strided slices (NCHW): made
                # channels_last so that the concatenation (and the whole estimator) stays channels_last
                cl = torch.channels_last
                x = torch.cat((self.volume(f1, fr1, fl2, fr2), f1, sf_up.contiguous(memory_format=cl),
                               feat_up.contiguous(memory_format=cl)), 1)
            refine = k == 2 and self.refiners is not None
            extra = {n: r.first for n, r in self.refiners.items()} if refine else None
            sf, firsts, up = self.estimators[str(k)](x, extra, fused=self.fused)
            if refine:
                res = torch.cat([self.refiners[n].forward_from_first(firsts[n]) for n in ("d1", "d12", "flow")], 1)
                sf = sf + res
            outs.append(sf)
        return outs[::-1]

    @torch.no_grad()
    def predict(self, l1, r1, l2, r2) -> dict[str, torch.Tensor]:
        """B×3×H×W in [0, 1], any H, W -> dict d1 B×1×H×W, d2 B×1×H×W, flow B×2×H×W in positive px.

        Reflect-pads to multiples of 64 (top/left get (pad)//2, as the official Padder), runs, upsamples the
        refined level-2 output to the padded size and centre-crops. Disparities are clipped at >= 0.
        """
        h, w = l1.shape[-2:]
        hp, wp = 64 * math.ceil(h / 64), 64 * math.ceil(w / 64)
        top, left = (hp - h) // 2, (wp - w) // 2
        pad = (left, wp - w - left, top, hp - h - top)
        # reflect (as the official Padder) needs pad < size; tiny test images fall back to replicate
        mode = "reflect" if max(pad[:2]) < w and max(pad[2:]) < h else "replicate"
        imgs = [F.pad(x, pad, mode=mode) if any(pad) else x for x in (l1, r1, l2, r2)]
        out = from_model_units(self(*imgs)[0].float(), (hp, wp))
        out = {k: v[..., top : top + h, left : left + w] for k, v in out.items()}
        out["d1"] = out["d1"].clamp_min(0)
        out["d2"] = out["d2"].clamp_min(0)
        return out


def to_model_units(d1: torch.Tensor, d2: torch.Tensor, flow: torch.Tensor) -> torch.Tensor:
    """Positive-px targets (B×1×H×W, B×1×H×W, B×2×H×W) -> B×4×H×W [−D1/20, −D2/20, u/20, v/20]."""
    return torch.cat((-d1, -d2, flow), 1) / SCALE


def from_model_units(pred: torch.Tensor, out_size: tuple[int, int] | None = None) -> dict[str, torch.Tensor]:
    """B×4×h×w model-unit prediction -> dict d1, d2 (B×1×H×W), flow (B×2×H×W) in positive px at out_size.

    Values are ×20 only (they are already full-resolution px); resizing is TF1 ``resize_bilinear``
    (align_corners=False, legacy mapping src = dst·in/out), as the official test code. No clipping here.
    """
    px = pred * SCALE
    if out_size is not None and tuple(out_size) != tuple(px.shape[-2:]):
        px = resize_bilinear_tf1(px, out_size)
    return {"d1": -px[:, 0:1], "d2": -px[:, 1:2], "flow": px[:, 2:4]}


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
