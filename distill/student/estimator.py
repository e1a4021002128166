"""The per-level scene-flow estimator (docs/student.md): a shared backbone and three heads (D1, D12, flow).

With dense connections every feature conv outputs ``cat([its input, conv(input)])`` (input first); the prediction
convs are linear. ζ of a head is the tensor its prediction conv reads.
"""

from __future__ import annotations

import torch
from torch import nn

from distill.student.encoder import conv
from distill.student.units import SF_CHANNELS

HEADS = tuple(zip(("d1", "d12", "flow"), SF_CHANNELS, strict=True))  # (module name, channels), order [D1, D2, u, v]


class DenseStack(nn.Module):
    """Convs of the given widths; dense: out = cat(in, conv(in)) after each. ``out_channels`` gives the width."""

    def __init__(self, cin: int, widths: tuple[int, ...], dense: bool) -> None:
        super().__init__()
        self.dense = dense
        layers = []
        for cout in widths:
            layers.append(conv(cin, cout))
            cin = cin + cout if dense else cout
        self.layers = nn.ModuleList(layers)
        self.out_channels = cin

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self.layers:
            x = torch.cat((x, layer(x)), 1) if self.dense else layer(x)
        return x


class Estimator(nn.Module):
    """forward(x: B×cin×h×w) -> (sf, zetas, prior):

    - sf: B×4×h×w [D1, D2, u, v] in model units (the estimate itself; the prior is not added to it);
    - zetas: head name -> ζ, the B×zeta_channels×h×w features the head's prediction conv reads;
    - prior: None at level 2, else (sf↑ B×4×2h×2w, ζ↑ B×4×2h×2w [ζD1↑, ζD2↑, ζF↑ (2)]) for the next finer level:
      the learned 4×4 stride-2 transposed convs of levels 6..3 (values are not rescaled).
    """

    def __init__(self, cin: int, backbone: tuple[int, ...], head: tuple[int, ...], dense: bool, upsample: bool):
        super().__init__()
        self.backbone = DenseStack(cin, backbone, dense)
        self.heads = nn.ModuleDict()
        self.preds = nn.ModuleDict()
        self.up_sf = nn.ModuleDict() if upsample else None
        self.up_feat = nn.ModuleDict() if upsample else None
        for name, n in HEADS:
            self.heads[name] = DenseStack(self.backbone.out_channels, head, dense)
            zc = self.heads[name].out_channels
            self.preds[name] = conv(zc, n, act=False)
            if upsample:
                self.up_sf[name] = nn.ConvTranspose2d(n, n, 4, 2, 1)
                self.up_feat[name] = nn.ConvTranspose2d(zc, n, 4, 2, 1)
        self.zeta_channels = self.heads["d1"].out_channels

    def forward(self, x: torch.Tensor):
        x = self.backbone(x)
        zetas = {name: self.heads[name](x) for name, _ in HEADS}
        outs = {name: self.preds[name](zetas[name]) for name, _ in HEADS}
        sf = torch.cat([outs[name] for name, _ in HEADS], 1)
        prior = None
        if self.up_sf is not None:
            sf_up = torch.cat([self.up_sf[name](outs[name]) for name, _ in HEADS], 1)
            zeta_up = torch.cat([self.up_feat[name](zetas[name]) for name, _ in HEADS], 1)
            prior = (sf_up, zeta_up)
        return sf, zetas, prior
