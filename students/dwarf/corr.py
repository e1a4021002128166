"""DWARF's correlation layers (specs/dwarf.md §1.5): 1D (stereo), 2D (flow) and 3D (correlation over correlations).

All volumes are channel *means* of products, zero padded, with the displacement index laid out as
``(dy + ry) * (2 rx + 1) + (dx + rx)`` (dy outer, dx inner). The LeakyReLU(0.1) that follows every volume in DWARF
is applied by the model, not here, so these functions are plain correlations.

Implementations (measured in benchmarks/bench_corr.py, numbers in docs/student.md):
- ``naive``: one multiply + mean per displacement under autograd (the reference shape of the TF code).
- ``shift``: the same loop inside a custom autograd Function: forward and backward accumulate in place
  into preallocated buffers and keep only the two inputs for backward (no per-displacement graph).
- ``unfold``: channels-last, per dy a strided window over x and one batched matmul for all 2rx+1 dx.
The default (``DEFAULT_IMPL``) is the fastest forward+backward measured on this CPU.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

IMPLS = ("naive", "shift", "unfold")
DEFAULT_IMPL = "shift"


def correlation(a: torch.Tensor, b: torch.Tensor, rx: int, ry: int, impl: str | None = None) -> torch.Tensor:
    """Local correlation ``out[:, (dy+ry)*(2rx+1) + dx+rx] = mean_c a(y, x) * b(y+dy, x+dx)`` (zero padded).

    Args:
        a, b: B×C×H×W feature maps (same shape).
        rx, ry: horizontal / vertical search radius (ry=0 gives DWARF's symmetric 1D search).
        impl: one of IMPLS; None = DEFAULT_IMPL.
    Returns:
        B×(2rx+1)(2ry+1)×H×W.
    """
    if a.shape != b.shape:
        raise ValueError(f"correlation inputs differ in shape: {tuple(a.shape)} vs {tuple(b.shape)}")
    impl = impl or DEFAULT_IMPL
    if impl == "naive":
        return _corr_naive(a, b, rx, ry)
    if impl == "shift":
        return _ShiftCorr.apply(a, b, rx, ry)
    if impl == "unfold":
        return _corr_unfold(a, b, rx, ry)
    raise ValueError(f"unknown correlation impl {impl!r}; expected one of {IMPLS}")


def corr1d(a: torch.Tensor, b: torch.Tensor, radius: int = 4, impl: str | None = None) -> torch.Tensor:
    """Symmetric horizontal correlation, shifts −radius..+radius: B×(2r+1)×H×W."""
    return correlation(a, b, radius, 0, impl)


def corr2d(a: torch.Tensor, b: torch.Tensor, radius: int = 4, impl: str | None = None) -> torch.Tensor:
    """Square 2D correlation, (2r+1)² channels, dy outer: B×(2r+1)²×H×W."""
    return correlation(a, b, radius, radius, impl)


def corr3d(c1: torch.Tensor, c2: torch.Tensor, radius: int = 4, rz: int = 0, impl: str | None = None) -> torch.Tensor:
    """Correlation over correlations: for h in −rz..rz, corr2d(c1, c2 shifted by h along its channel axis).

    Channel d of c1 meets channel d+h of c2 (zero fill); the mean runs over all channels of the volume, zero-filled
    ones included (specs/dwarf.md §1.5). Output: B×(2r+1)²(2rz+1)×H×W with h as the outer index.
    """
    if rz < 0:
        raise ValueError(f"rz must be >= 0, got {rz}")
    outs = []
    for h in range(-rz, rz + 1):
        outs.append(corr2d(c1, _shift_channels(c2, h), radius, impl))
    return outs[0] if len(outs) == 1 else torch.cat(outs, 1)


def _shift_channels(x: torch.Tensor, h: int) -> torch.Tensor:
    """y[:, d] = x[:, d + h], zero where d + h is out of range."""
    if h == 0:
        return x
    c = x.shape[1]
    if abs(h) >= c:
        return torch.zeros_like(x)
    if h > 0:
        return F.pad(x[:, h:], (0, 0, 0, 0, 0, h))
    return F.pad(x[:, : c + h], (0, 0, 0, 0, -h, 0))


def _corr_naive(a: torch.Tensor, b: torch.Tensor, rx: int, ry: int) -> torch.Tensor:
    h, w = a.shape[-2:]
    bp = F.pad(b, (rx, rx, ry, ry))
    outs = []
    for dy in range(2 * ry + 1):
        for dx in range(2 * rx + 1):
            outs.append((a * bp[:, :, dy : dy + h, dx : dx + w]).mean(1, keepdim=True))
    return torch.cat(outs, 1)


class _ShiftCorr(torch.autograd.Function):
    """Loop over displacements without an autograd graph per shift; analytic backward.

    forward:  out_d = mean_c a * shift_d(b)
    backward: grad_a = Σ_d g_d * shift_d(b) / C ;  grad_b = Σ_d unshift_d(g_d * a) / C
    Only the cropped region that is inside the image contributes, so no padded copy of b is made.
    """

    @staticmethod
    def forward(ctx, a, b, rx, ry):  # noqa: D401 - autograd signature
        ctx.save_for_backward(a, b)
        ctx.r = (rx, ry)
        n, c, h, w = a.shape
        out = a.new_zeros(n, (2 * rx + 1) * (2 * ry + 1), h, w)
        prod = torch.empty_like(a)
        k = 0
        for dy in range(-ry, ry + 1):
            for dx in range(-rx, rx + 1):
                ya, yb, hh = _span(dy, h)
                xa, xb, ww = _span(dx, w)
                if hh > 0 and ww > 0:
                    p = prod[:, :, :hh, :ww]
                    torch.mul(a[:, :, ya : ya + hh, xa : xa + ww], b[:, :, yb : yb + hh, xb : xb + ww], out=p)
                    out[:, k, ya : ya + hh, xa : xa + ww] = p.sum(1)
                k += 1
        return out.div_(c)

    @staticmethod
    def backward(ctx, g):
        a, b = ctx.saved_tensors
        rx, ry = ctx.r
        n, c, h, w = a.shape
        g = g / c
        ga = torch.zeros_like(a) if ctx.needs_input_grad[0] else None
        gb = torch.zeros_like(b) if ctx.needs_input_grad[1] else None
        k = 0
        for dy in range(-ry, ry + 1):
            for dx in range(-rx, rx + 1):
                ya, yb, hh = _span(dy, h)
                xa, xb, ww = _span(dx, w)
                if hh > 0 and ww > 0:
                    gk = g[:, k : k + 1, ya : ya + hh, xa : xa + ww]
                    if ga is not None:
                        ga[:, :, ya : ya + hh, xa : xa + ww].addcmul_(gk, b[:, :, yb : yb + hh, xb : xb + ww])
                    if gb is not None:
                        gb[:, :, yb : yb + hh, xb : xb + ww].addcmul_(gk, a[:, :, ya : ya + hh, xa : xa + ww])
                k += 1
        return ga, gb, None, None


def _span(d: int, n: int) -> tuple[int, int, int]:
    """For shift d on an axis of length n: (start in a, start in b, length) of the in-range overlap."""
    if d >= 0:
        return 0, d, n - d
    return -d, 0, n + d


def _corr_unfold(a: torch.Tensor, b: torch.Tensor, rx: int, ry: int) -> torch.Tensor:
    """Channels-last: per dy, (B·H·W)×1×C @ (B·H·W)×C×(2rx+1) over a strided x-window of padded b."""
    n, c, h, w = a.shape
    kx = 2 * rx + 1
    al = a.permute(0, 2, 3, 1).unsqueeze(-2)  # B×H×W×1×C
    bp = F.pad(b, (rx, rx, ry, ry)).permute(0, 2, 3, 1)  # B×(H+2ry)×(W+2rx)×C
    outs = []
    for dy in range(2 * ry + 1):
        win = bp[:, dy : dy + h].unfold(2, kx, 1)  # B×H×W×C×kx (view)
        outs.append(torch.matmul(al, win).squeeze(-2))  # B×H×W×kx
    out = torch.cat(outs, -1) if len(outs) > 1 else outs[0]
    return out.permute(0, 3, 1, 2).div(c).contiguous()
