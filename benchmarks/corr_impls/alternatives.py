"""Correlation implementations that were measured against the model's and serve no default (benchmarks only).

Each has the contract of ``distill.student.corr.correlation(a, b, rx, ry)``: B×C×H×W inputs, the channel mean of
products over (2ry+1)(2rx+1) displacements, zero padded, dy outer. Figures: docs/student.md.
- ``unfold``: channels-last, per dy a strided window over x and one batched matmul for all 2rx+1 dx.
- ``grouped``: a depthwise (groups = C) conv of b with one one-hot kernel per displacement makes every shifted
  copy of b at once (C·K channels), then one broadcast multiply with a and a channel mean. It moves C·K·H·W
  values and was the slowest and most memory-hungry variant measured.
- ``compiled``: the naive loop through ``torch.compile`` (one fused kernel per (rx, ry); the first call compiles,
  ~7 s for the 1D layer on a 2-vCPU VM; needs the compile backend: a C++ compiler on CPU, Triton on CUDA).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from distill.student.corr import correlation

_COMPILED: dict[tuple[int, int], object] = {}


def corr_unfold(a: torch.Tensor, b: torch.Tensor, rx: int, ry: int) -> torch.Tensor:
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


def _shift_bank(c: int, rx: int, ry: int, like: torch.Tensor) -> torch.Tensor:
    """(C·K)×1×(2ry+1)×(2rx+1) one-hot kernels: with groups=C and padding (ry, rx), output channel c·K + k of the
    conv is b_c(y + dy, x + dx) for displacement k = (dy+ry)(2rx+1) + dx+rx (conv2d is a cross-correlation)."""
    kx, ky = 2 * rx + 1, 2 * ry + 1
    k = kx * ky
    w = torch.zeros(k, 1, ky, kx, dtype=like.dtype, device=like.device)
    i = torch.arange(k, device=like.device)
    w[i, 0, i // kx, i % kx] = 1
    return w.repeat(c, 1, 1, 1)


def corr_grouped(a: torch.Tensor, b: torch.Tensor, rx: int, ry: int) -> torch.Tensor:
    """Every shifted b from one grouped conv (B×C·K×H×W), then mean_c a·shifted: B×K×H×W."""
    n, c, h, w = a.shape
    k = (2 * rx + 1) * (2 * ry + 1)
    shifted = F.conv2d(b, _shift_bank(c, rx, ry, b), padding=(ry, rx), groups=c).reshape(n, c, k, h, w)
    return (a.unsqueeze(2) * shifted).mean(1)


def corr_compiled(a: torch.Tensor, b: torch.Tensor, rx: int, ry: int) -> torch.Tensor:
    """The naive loop compiled by torch.compile, one compiled function per (rx, ry)."""
    fn = _COMPILED.get((rx, ry))
    if fn is None:
        fn = _COMPILED[(rx, ry)] = torch.compile(lambda x, y: correlation(x, y, rx, ry, "naive"), dynamic=False)
    try:
        return fn(a, b)
    except Exception as e:  # noqa: BLE001  (dynamo/inductor raise many types; the message says what failed)
        raise RuntimeError(f"correlation impl 'compiled' failed in torch.compile ({type(e).__name__}: "
                           f"{str(e)[:300]}); use an eager impl (shift, band)") from e
