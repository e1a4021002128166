"""DWARF's correlation layers (docs/student.md): 1D (stereo), 2D (flow) and 3D (correlation over correlations).

All volumes are channel *means* of products, zero padded, with the displacement index laid out as
``(dy + ry) * (2 rx + 1) + (dx + rx)`` (dy outer, dx inner). The LeakyReLU(0.1) that follows every volume in DWARF
is applied by the model, not here, so these functions are plain correlations.

Implementations (each serves a default or a measured need; the figures, and the alternatives that served
neither, are in docs/student.md and benchmarks/corr_impls/):
- ``naive``: one multiply + mean per displacement under autograd: the definition, in the shape of the TF code.
- ``shift``: the same loop inside a custom autograd Function: forward and backward accumulate in place
  into preallocated buffers and keep only the two inputs for backward (no per-displacement graph). The fallback
  of ``rows``, and the implementation the FLOP count runs (distill/student/info.py).
- ``band`` (default): channels-last, the row is cut into tiles of T columns and each tile of a meets the
  T+2rx columns of b it can reach in ONE batched matmul for all dy and tiles (T×C @ C×(T+2rx)); the 2rx+1
  diagonals of each T×(T+2rx) block are the correlation. It does (T+2rx)/(2rx+1) times the needed FLOPs but runs
  as a handful of ops instead of 2-3 per displacement; autograd differentiates it (no custom backward).
- ``rows`` (default for the 1D layer on NCHW inputs): banded GEMMs over the flattened rows, no copy of a or b
  (distill/student/corr_rows.py); 2D/3D layers run ``band``, and 1D planes no tile width fits run ``shift`` (on
  NCHW the faster of the two: 2.1x against 1.3x the naive loop).
The eager default (:func:`default_impl`) is the fastest forward+backward measured on this CPU: ``band``, except
``rows`` for the 1D layer on NCHW inputs (``band`` would need a channels_last copy of both inputs there).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager

import torch
import torch.nn.functional as F

from distill.student.corr_rows import corr1d_rows, row_tile

IMPLS = ("naive", "shift", "band", "rows")
DEFAULT_IMPL = "band"  # every layer on channels_last inputs; 2D and 3D on NCHW
DEFAULT_IMPL_1D = "rows"  # the 1D layer on NCHW inputs
BAND_TILE = 32  # 1D tile width: GEMMs of 32×C @ C×(32+2rx); larger = bigger GEMMs but more wasted FLOPs
BAND_TILE_2D = 8  # 2D tiles of 8×8 pixels against (8+2ry)×(8+2rx) windows
# below 16 channels (the 3D layer's 9) the GEMMs are too shallow to pay for the 3.2x wasted FLOPs of 8×8 tiles:
# 4×4 tiles (1.8x) ran the 9-channel level-2 volume 22.2 vs 25.2 ms fwd+bwd (channels_last, interleaved, dev VM);
# at 16 channels the two were even, at 32 8×8 won
BAND_TILE_2D_FEW_CHANNELS, FEW_CHANNELS = 4, 16
_FORCED: tuple[Callable[..., torch.Tensor], bool] | None = None  # (fn, all layers) while forced_impl is entered


def default_impl(ry: int, channels_last: bool = False) -> str:
    """The eager implementation used when none is asked for: DEFAULT_IMPL, except DEFAULT_IMPL_1D for the 1D
    layer (ry == 0) on NCHW-contiguous inputs. On channels_last inputs (the model's layout) ``band`` needs no
    permute copy and the full model ran faster with it (benchmarks/corr_impls/bench_corr_in_model.py: fp32 forward at
    1280×384, 2.65 s with band against 3.14 s with shift for the 1D layers)."""
    return DEFAULT_IMPL_1D if ry == 0 and not channels_last else DEFAULT_IMPL


@contextmanager
def forced_impl(fn: Callable[[torch.Tensor, torch.Tensor, int, int], torch.Tensor],
                all_layers: bool = False) -> Iterator[None]:
    """For the duration, every :func:`correlation` asked for no implementation (``impl`` None: the model's
    default) returns ``fn(a, b, rx, ry)`` instead: the 1D layers' (ry == 0) only, or every layer's with
    ``all_layers``. How a benchmark times an implementation inside the model, one of IMPLS or another with the same
    contract (benchmarks/corr_impls/bench_corr_in_model.py); ``fn`` may call :func:`correlation` with an ``impl``.
    Process-wide (not per thread); the previous setting comes back on exit."""
    global _FORCED
    before, _FORCED = _FORCED, (fn, all_layers)
    try:
        yield
    finally:
        _FORCED = before


def correlation(a: torch.Tensor, b: torch.Tensor, rx: int, ry: int, impl: str | None = None) -> torch.Tensor:
    """Local correlation ``out[:, (dy+ry)*(2rx+1) + dx+rx] = mean_c a(y, x) * b(y+dy, x+dx)`` (zero padded).

    Args:
        a, b: B×C×H×W feature maps (same shape).
        rx, ry: horizontal / vertical search radius (ry=0 gives DWARF's symmetric 1D search).
        impl: one of IMPLS; None = :func:`default_impl` (or the function :func:`forced_impl` sets).
    Returns:
        B×(2rx+1)(2ry+1)×H×W.
    """
    if a.shape != b.shape:
        raise ValueError(f"correlation inputs differ in shape: {tuple(a.shape)} vs {tuple(b.shape)}")
    if impl is None:
        if _FORCED is not None and (_FORCED[1] or ry == 0):
            return _FORCED[0](a, b, rx, ry)
        channels_last = a.shape[1] > 1 and a.is_contiguous(memory_format=torch.channels_last)
        impl = default_impl(ry, channels_last)
    if impl == "naive":
        return _corr_naive(a, b, rx, ry)
    if impl == "shift":
        return _ShiftCorr.apply(a, b, rx, ry)
    if impl == "band":
        return _corr_band(a, b, rx, ry)
    if impl == "rows":
        if ry > 0:
            return _corr_band(a, b, rx, ry)
        tile = row_tile(a.shape[-2], a.shape[-1], rx)
        return _ShiftCorr.apply(a, b, rx, ry) if tile is None else corr1d_rows(a, b, rx, tile)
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
    ones included, as the official code. Output: B×(2r+1)²(2rz+1)×H×W with h as the outer index.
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


def _tiles(n: int, tile: int) -> tuple[int, int]:
    """(number of tiles, tile size): the fewest tiles of at most ``tile`` cells covering n (padding < count)."""
    nb = -(-n // tile)
    return nb, -(-n // nb)


def _corr_band(a: torch.Tensor, b: torch.Tensor, rx: int, ry: int) -> torch.Tensor:
    """Tiled batched matmul (see module doc). Returns a channels-last B×K×H×W tensor.

    a is cut into ty×tx pixel tiles; each tile meets the (ty+2ry)×(tx+2rx) window of zero-padded b around it in
    one GEMM (ty·tx × C @ C × window); the correlation is the "diagonal" m[(iy, ix), (iy+dy, ix+dx)], read with
    one strided view. 2D: 8×8 tiles (16×16 windows, 3.2× the needed FLOPs at r=4), 4×4 below 16 channels;
    1D: 1×32 (40/9 = 4.4×).
    """
    n, c, h, w = a.shape
    t2 = BAND_TILE_2D_FEW_CHANNELS if c < FEW_CHANNELS else BAND_TILE_2D
    ty_max, tx_max = (1, BAND_TILE) if ry == 0 else (t2, t2)
    nby, ty = _tiles(h, ty_max)
    nbx, tx = _tiles(w, tx_max)
    hp, wp, ky, kx = nby * ty, nbx * tx, 2 * ry + 1, 2 * rx + 1
    wy, wx = ty + 2 * ry, tx + 2 * rx  # window size
    # the channel mean's 1/C goes on whichever is smaller, a (C channels) or the output (K): 2D/3D scale a
    # (3D level 2 fwd+bwd 26.1 -> 19.5 ms, interleaved, dev VM), 1D (K = 9 < C) the output
    pre = ky * kx > c
    al = F.pad(a.permute(0, 2, 3, 1) * (1.0 / c) if pre else a.permute(0, 2, 3, 1), (0, 0, 0, wp - w, 0, hp - h))
    tiles = al.reshape(n, nby, ty, nbx, tx, c).permute(0, 1, 3, 2, 4, 5).reshape(-1, ty * tx, c)
    bl = F.pad(b.permute(0, 2, 3, 1), (0, 0, rx, rx + wp - w, ry, ry + hp - h))  # zeros outside the image
    win = bl.unfold(1, wy, ty).unfold(2, wx, tx)  # B×nby×nbx×C×wy×wx (a view)
    m = torch.bmm(tiles, win.reshape(-1, c, wy * wx))  # N×(ty·tx)×(wy·wx)
    # m[t, iy*tx + ix, (iy+dy)*wx + ix+dx]: strides over (t, iy, ix, dy, dx) in m's flat storage
    cols = wy * wx
    band = _StridedGather.apply(m, (m.shape[0], ty, tx, ky, kx), (ty * tx * cols, tx * cols + wx, cols + 1, wx, 1))
    out = band.reshape(n, nby, nbx, ty, tx, ky * kx).permute(0, 1, 3, 2, 4, 5).reshape(n, hp, wp, ky * kx)
    out = out[:, :h, :w].permute(0, 3, 1, 2)
    return out if pre else out.div(c)


class _StridedGather(torch.autograd.Function):
    """y = contiguous copy of the non-overlapping strided view x.as_strided(size, stride); backward scatters g
    into zeros with the same view (a plain strided copy: autograd's generic as_strided backward is far slower)."""

    @staticmethod
    def forward(ctx, x, size, stride):  # noqa: D401 - autograd signature
        ctx.geom = (x.shape, size, stride)
        return x.as_strided(size, stride).contiguous()

    @staticmethod
    def backward(ctx, g):
        shape, size, stride = ctx.geom
        gx = g.new_zeros(shape)
        gx.as_strided(size, stride).copy_(g)
        return gx, None, None
