"""DWARF (Aleotti et al., AAAI 2020) as its official code builds it (docs/student.md, forward pass).

The forward follows the paper's architecture: a feature pyramid shared by the four images; then, coarse to fine,
at every level k: warp the right / next features by the upsampled estimate of level k+1, build the cost volumes
(1D correlations for the two disparities, 2D for the optical flow, a 3D correlation over the two 1D volumes for
the scene flow), and let the level's estimator predict [D1, D2, flow]; a context network refines level 2.
The comments name the steps of docs/student.md's "forward pass, in the paper's terms". Outputs are in model
units (distill/student/units.py); ``predict`` returns positive px.
"""

from __future__ import annotations

import contextlib
import math

import torch
import torch.nn.functional as F
from torch import nn

from distill.student.backend import FUSED, check_backend, network_layout
from distill.student.config import DwarfConfig
from distill.student.corr import corr1d, corr2d, corr3d
from distill.student.encoder import Encoder
from distill.student.estimator import Estimator
from distill.student.fused import FusedLevel, fusable
from distill.student.refine import context_nets, context_residual
from distill.student.units import from_model_units, split_sf
from distill.student.warp import warp_backward, warp_horizontal

LEVELS = (6, 5, 4, 3, 2)  # decoder levels, coarse to fine


class DWARF(nn.Module):
    """forward(l1, r1, l2, r2: B×3×H×W float in [0, 1], H and W multiples of 64)
    -> [sf2, sf3, sf4, sf5, sf6]: B×4×H/2^k×W/2^k [D1, D2, u, v] in model units, finest (level 2, refined) first.

    ``backend`` ("fused", the default, or "reference"; distill/student/backend.py) chooses how the forward is
    evaluated, not what it computes. ``fp32_encoder`` (True): under autocast the encoder still runs in fp32
    (see forward; experiments/bf16_inference measures both).
    """

    fp32_encoder = True

    def __init__(self, config: DwarfConfig) -> None:
        super().__init__()
        self.config = c = config
        self.encoder = Encoder(c.enc_channels)
        nd1 = 2 * c.radius + 1
        n_corr = 2 * nd1 + nd1 * nd1 + (nd1 * nd1 * (2 * c.rz + 1) if c.corr3d else 0)
        self.corr_channels = n_corr
        self.estimators = nn.ModuleDict()
        for k in LEVELS:
            # level 6 sees the cost volume only; finer levels also φL1, sf↑ (4) and ζ↑ (4)
            cin = n_corr if k == 6 else n_corr + c.enc_channels[k - 1] + 8
            self.estimators[str(k)] = Estimator(cin, c.est_channels, c.head_channels, c.dense, upsample=k > 2)
        zc = self.estimators["2"].zeta_channels
        self.refiners = context_nets(zc, c.refine_channels, c.refine_dilations) if c.refine else None
        # the fused backend's levels (fused.py): the estimators' and context nets' own parameters, outside the state
        self.fused_levels = {str(k): FusedLevel(self.estimators[str(k)], self._context(k)) for k in LEVELS
                      if fusable(self.estimators[str(k)], self._context(k))}
        self.backend = FUSED
        self.reset_parameters()

    @property
    def backend(self) -> str:
        return self._backend

    @backend.setter
    def backend(self, name: str) -> None:
        self._backend = check_backend(name)

    def _context(self, k: int) -> nn.ModuleDict | None:
        return self.refiners if k == 2 else None

    def _apply(self, fn, recurse=True):
        # module conversions (.to, .half, .double, ...) replace the parameters' data without bumping their versions
        for level in getattr(self, "fused_levels", {}).values():
            level.cache.clear()
        return super()._apply(fn, recurse)

    def reset_parameters(self) -> None:
        """Zero biases; weights Xavier-uniform (the slim default) or He-uniform for LeakyReLU(0.1) (config.init)."""
        for m in self.modules():
            if isinstance(m, nn.Conv2d | nn.ConvTranspose2d):
                if self.config.init == "kaiming":
                    nn.init.kaiming_uniform_(m.weight, a=0.1, nonlinearity="leaky_relu")
                else:
                    nn.init.xavier_uniform_(m.weight)
                nn.init.zeros_(m.bias)

    def cost_volume(self, phi_l1, phi_r1, phi_l2, phi_r2) -> torch.Tensor:
        """[C_D1, C_D2, C_3D, C_F] (C_3D only with config.corr3d), each LeakyReLU(0.1)'d: B×corr_channels×h×w.

        Inputs are the level's features, R1, L2 and R2 already warped (levels 5..2) or raw (level 6); with
        config.cosine each pixel's feature vector is scaled to unit length first.
        """
        c = self.config
        act = nn.functional.leaky_relu
        if c.cosine:  # unit feature vectors: a match is a direction, whatever the features' scale
            phi_l1, phi_r1, phi_l2, phi_r2 = (F.normalize(x, dim=1) for x in (phi_l1, phi_r1, phi_l2, phi_r2))
        c_d1 = act(corr1d(phi_l1, phi_r1, c.radius, c.corr_impl), 0.1)  # stereo at t: L1 against R1
        c_d2 = act(corr1d(phi_l2, phi_r2, c.radius, c.corr_impl), 0.1)  # stereo at t+1: L2 against R2
        c_f = act(corr2d(phi_l1, phi_l2, c.radius, c.corr_impl), 0.1)  # optical flow: L1 against L2
        if not c.corr3d:
            return torch.cat((c_d1, c_d2, c_f), 1)
        # the 3D correlation: the two 1D volumes correlated over a 2D window, displacements as channels
        c_3d = act(corr3d(c_d1, c_d2, c.radius, c.rz, c.corr_impl), 0.1)
        return torch.cat((c_d1, c_d2, c_3d, c_f), 1)

    def estimate(self, k: int, x: torch.Tensor):
        """Level k's estimator on its input x, and at level 2 the context network: (sf_k B×4×h×w, prior for
        level k−1: None at level 2, else (sf↑, ζ↑) B×4×2h×2w)."""
        if self.backend == FUSED and str(k) in self.fused_levels:
            return self.fused_levels[str(k)](x)
        est, context = self.estimators[str(k)], self._context(k)
        sf, zetas, prior = est(x)  # step 4, estimator; step 5, upsampling (the prior)
        if context is not None:
            sf = sf + context_residual(context, zetas)  # step 6, context network: a residual from each head's ζ
        return sf, prior

    def forward(self, l1, r1, l2, r2) -> list[torch.Tensor]:
        b, _, h, w = l1.shape
        if h % 64 or w % 64:
            raise ValueError(f"DWARF needs H and W divisible by 64, got {h}×{w} (use predict(), which pads)")
        # step 1, features φ: one encoder, one set of weights, the four images in one batch
        images = network_layout(torch.cat((l1, r1, l2, r2), 0), self.backend)
        # the encoder runs in fp32 even under autocast: the normalised correlations amplify the rounding of bf16
        # features, which moved trained students' outputs by up to 16 % (fp32 features: under 0.5 %;
        # experiments/bf16_inference), and its convs are a small share of the FLOPs
        fp32 = torch.autocast(images.device.type, enabled=False) if self.fp32_encoder else contextlib.nullcontext()
        with fp32:
            feats = self.encoder(images)
        pyramid = {k: feats[k].split(b, 0) for k in LEVELS}
        estimates: list[torch.Tensor] = []
        prior = None
        for k in LEVELS:
            phi_l1, phi_r1, phi_l2, phi_r2 = pyramid[k]
            if prior is None:  # step 2, level 6: no estimate to warp by
                x = self.cost_volume(phi_l1, phi_r1, phi_l2, phi_r2)
            else:
                sf_up, zeta_up = prior
                # step 3: the upsampled estimate in px of level k (model units are full-resolution px / scale)
                d1_up, d2_up, flow_up = split_sf(sf_up * (self.config.scale / 2**k))
                phi_r1_w = warp_horizontal(phi_r1, d1_up)  # R1 at (x + D1, y)
                phi_l2_w = warp_backward(phi_l2, flow_up)  # L2 at (x + u, y + v)
                phi_r2_w = warp_backward(phi_r2, flow_up + horizontal(d2_up))  # R2 at (x + u + D2, y + v)
                volume = self.cost_volume(phi_l1, phi_r1_w, phi_l2_w, phi_r2_w)
                x = torch.cat((volume, phi_l1, sf_up, zeta_up), 1)  # L1 is never warped
            sf, prior = self.estimate(k, x)  # steps 4-6
            estimates.append(sf)
        return estimates[::-1]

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
        out = from_model_units(self(*imgs)[0].float(), (hp, wp), self.config.scale)
        out = {k: v[..., top : top + h, left : left + w] for k, v in out.items()}
        out["d1"] = out["d1"].clamp_min(0)
        out["d2"] = out["d2"].clamp_min(0)
        return out


def horizontal(d: torch.Tensor) -> torch.Tensor:
    """A B×1×h×w horizontal displacement as the B×2×h×w flow [d, 0]."""
    return F.pad(d, (0, 0, 0, 0, 0, 1))
