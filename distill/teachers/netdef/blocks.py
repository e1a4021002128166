"""netdef_slim building blocks in PyTorch (docs/teachers_netdef.md). Tensors are B×C×H×W float32.

Module attribute names mirror the TF variable scopes so that parameter names map one to one onto the
checkpoint (netdef/names.py): ``Conv.weight`` ↔ ``.../kernel``, ``Predict.conv`` ↔ ``.../predict/conv``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

LEAK = 0.1  # lmbspecialops leaky_relu default


class Conv(nn.Conv2d):
    """conv_nl: symmetric zero pad k//2, conv with stride s, bias, LeakyReLU(0.1)."""

    def __init__(self, cin: int, cout: int, k: int, s: int = 1) -> None:
        super().__init__(cin, cout, k, stride=s, padding=k // 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.leaky_relu(super().forward(x), LEAK)


class Deconv(nn.ConvTranspose2d):
    """upconv_nl: transposed conv k4 s2, TF 'same' (= torch padding 1 on even sizes), bias, LeakyReLU(0.1)."""

    def __init__(self, cin: int, cout: int) -> None:
        super().__init__(cin, cout, 4, stride=2, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:  # type: ignore[override]
        return F.leaky_relu(super().forward(x), LEAK)


class Predict(nn.Module):
    """``predict/conv``: a linear 3×3 conv to the N prediction channels."""

    def __init__(self, cin: int, n: int) -> None:
        super().__init__()
        self.conv = nn.Conv2d(cin, n, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv(x)


class Refine(nn.Module):
    """refine(level): deconv the decoder tensor, concat [skip, deconv, upsampled raw prediction], predict.

    Returns (concat, prediction); the concat is the next level's decoder input.
    """

    def __init__(self, cin: int, cskip: int, cout: int, n: int) -> None:
        super().__init__()
        self.deconv = Deconv(cin, cout)
        self.predict = Predict(cskip + cout + n, n)

    def forward(self, x: torch.Tensor, skip: torch.Tensor, pred: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        up = self.deconv(x)
        cat = torch.cat([skip, up, resample(pred, up.shape[-2:])], 1)
        return cat, self.predict(cat)


def resample(x: torch.Tensor, size: tuple[int, int] | torch.Size, antialias: bool = False) -> torch.Tensor:
    """lmbspecialops resample: bilinear, pixel-centre mapping, values not rescaled.

    Its dropped-and-renormalised border taps equal torch's clamped ones for bilinear weights, so
    ``align_corners=False`` reproduces it; ``antialias`` widens the kernel when downsampling.
    """
    if tuple(x.shape[-2:]) == tuple(size):
        return x
    return F.interpolate(x, size=tuple(size), mode="bilinear", align_corners=False, antialias=antialias)


def _legacy_taps(n_in: int, n_out: int, device: torch.device) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    src = torch.arange(n_out, device=device, dtype=torch.float64) * (n_in / n_out)
    i0 = src.floor().clamp(max=n_in - 1)
    w1 = (src - i0).float()
    i0 = i0.long()
    return i0, (i0 + 1).clamp(max=n_in - 1), w1


def tf_resize(x: torch.Tensor, size: tuple[int, int] | torch.Size) -> torch.Tensor:
    """differentiable_resample: TF1 ``resize_images`` BILINEAR, align_corners=False (x_in = x_out·in/out,
    no half-pixel offset, right/bottom taps clamped). Values not rescaled."""
    h, w = x.shape[-2:]
    oh, ow = size
    if (h, w) == (oh, ow):
        return x
    y0, y1, wy = _legacy_taps(h, oh, x.device)
    x0, x1, wx = _legacy_taps(w, ow, x.device)
    rows = x[..., y0, :] * (1 - wy)[:, None] + x[..., y1, :] * wy[:, None]
    return rows[..., x0] * (1 - wx) + rows[..., x1] * wx


def warp(img: torch.Tensor, flow: torch.Tensor) -> torch.Tensor:
    """lmbspecialops flow_warp: out(x, y) = bilinear img at (x+u, y+v); 0 where that lies outside
    [0, W)×[0, H); the right/bottom neighbours are clamped. img B×C×H×W, flow B×2×H×W (px)."""
    b, c, h, w = img.shape
    gy, gx = torch.meshgrid(torch.arange(h, device=img.device, dtype=img.dtype),
                            torch.arange(w, device=img.device, dtype=img.dtype), indexing="ij")
    sx, sy = gx + flow[:, 0], gy + flow[:, 1]
    inside = (sx >= 0) & (sx < w) & (sy >= 0) & (sy < h)
    x0f, y0f = sx.floor().clamp(0, w - 1), sy.floor().clamp(0, h - 1)
    ax, ay = (sx - x0f).clamp(0, 1), (sy - y0f).clamp(0, 1)
    x0, y0 = x0f.long(), y0f.long()
    x1, y1 = (x0 + 1).clamp(max=w - 1), (y0 + 1).clamp(max=h - 1)
    flat = img.reshape(b, c, h * w)

    def tap(yy: torch.Tensor, xx: torch.Tensor) -> torch.Tensor:
        idx = (yy * w + xx).reshape(b, 1, h * w).expand(b, c, h * w)
        return flat.gather(2, idx).reshape(b, c, h, w)

    ax, ay = ax[:, None], ay[:, None]
    out = (tap(y0, x0) * (1 - ax) + tap(y0, x1) * ax) * (1 - ay) + (tap(y1, x0) * (1 - ax) + tap(y1, x1) * ax) * ay
    return out * inside[:, None].to(img.dtype)


def correlation_2d(a: torch.Tensor, b: torch.Tensor, max_disp: int = 20, stride: int = 2) -> torch.Tensor:
    """LSO correlation (k1, pad = max_disp, stride1 1, stride2 2): 21×21 = 441 channels, channel iy·21+ix is
    displacement ((iy−10)·2, (ix−10)·2); value = Σ_c a(x)·b(x+d) / C, zero outside. Followed by ReLU."""
    c, h, w = a.shape[1:]
    p = max_disp
    bp = F.pad(b, (p, p, p, p))
    out = []
    for dy in range(-p, p + 1, stride):
        for dx in range(-p, p + 1, stride):
            out.append((a * bp[:, :, p + dy : p + dy + h, p + dx : p + dx + w]).sum(1))
    return F.relu(torch.stack(out, 1) / c)


def correlation_1d(a: torch.Tensor, b: torch.Tensor, max_disp: int = 40) -> torch.Tensor:
    """LSO correlation_1d (k1, horizontal pad 40, stride 1, both directions): 81 channels, channel k is
    displacement k−40 px; value = Σ_c a(x, y)·b(x+d, y) / C, zero outside. Followed by ReLU."""
    c, w = a.shape[1], a.shape[3]
    bp = F.pad(b, (max_disp, max_disp))
    out = [(a * bp[..., max_disp + d : max_disp + d + w]).sum(1) for d in range(-max_disp, max_disp + 1)]
    return F.relu(torch.stack(out, 1) / c)
