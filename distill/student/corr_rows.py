"""The 1D correlation on NCHW inputs as banded GEMMs over the flattened rows (impl ``rows``, no layout copy).

For one image, each channel plane is a contiguous run of P = H·W values. Cut it into G = P/T tiles of T flat
positions; tile g of a (a T×C matrix, strides (1, P): a view) meets the T+2r positions of b around it (a C×(T+2r)
view, strides (P, 1)) in one batched GEMM over the tiles, and the 2r+1 diagonals of each T×(T+2r) block are the
correlation. Windows that run past a row's end read the next row: those products are the ones where x+d leaves
[0, W), and a K×W mask (which also carries the mean's 1/C) zeroes them. Only the first and the last tile, whose
windows leave the plane, use small zero-padded copies. So nothing of a or b is copied, unlike ``band``, which
needs channels_last, and ``shift``, which makes 2r+1 passes over both inputs (forward) and 2(2r+1) (backward).

Backward, the two input gradients are the same kind of GEMM: per tile, ga = b-window @ M and gb = a-window @ H,
where M and H are (T+2r)×T band matrices built from the (masked) output gradient; H reads it with the
displacement reversed. Each result tile (C×T) is written into the NCHW gradient with one strided copy.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

# tile widths tried in order: T must divide H·W, be >= r and leave >= 3 tiles. 16 ran the level-2 layer
# (32×96×320, r=4) fastest on the dev VM: fwd+bwd 5.1 ms against 6.2-6.4 ms for 12, 20, 24 and 32 (interleaved)
TILES = (16, 12, 20, 24, 8, 32, 10, 14, 18, 28, 6, 4)


def row_tile(h: int, w: int, r: int) -> int | None:
    """The tile width ``rows`` uses for an H×W plane and radius r, or None when no width fits."""
    p = h * w
    for t in TILES:
        if t >= r and p % t == 0 and p // t >= 3:
            return t
    return None


def corr1d_rows(a: torch.Tensor, b: torch.Tensor, r: int, tile: int | None = None) -> torch.Tensor:
    """``out[:, d + r] = mean_c a(y, x) * b(y, x + d)`` for d in −r..r, zero padded: B×(2r+1)×H×W (contiguous).

    tile: the tile width, :func:`row_tile` when None (callers that already asked pass it). Raises ValueError when
    no tile width fits the plane; callers fall back to another impl.
    """
    n, c, h, w = a.shape
    t = tile if tile is not None else row_tile(h, w, r)
    if t is None:
        raise ValueError(f"no row tile fits an {h}×{w} plane at radius {r}")
    return _RowBand.apply(a.contiguous(), b.contiguous(), r, t)


def _mask(k: int, w: int, r: int, c: int, like: torch.Tensor) -> torch.Tensor:
    """K×1×W: 1/C where 0 <= x + d < W (d = index − r), else 0."""
    x = torch.arange(w, device=like.device)
    d = torch.arange(k, device=like.device)[:, None] - r
    return (((x + d >= 0) & (x + d < w)).to(like.dtype) / c)[:, None, :]


def _edge_windows(x: torch.Tensor, t: int, r: int) -> torch.Tensor:
    """B×2×C×(T+2r): the windows of the first and the last tile, zero padded where they leave the plane."""
    p = x.shape[-1]
    return torch.stack((F.pad(x[:, :, : t + r], (r, 0)), F.pad(x[:, :, p - t - r :], (0, r))), 1)


class _RowBand(torch.autograd.Function):
    @staticmethod
    def forward(ctx, a, b, r, t):  # noqa: D401 - autograd signature
        n, c, h, w = a.shape
        p, k, wt = h * w, 2 * r + 1, t + 2 * r
        g = p // t
        af, bf = a.view(n, c, p), b.view(n, c, p)
        be = _edge_windows(bf, t, r)
        out = a.new_empty(n, k, p)
        diag = (t * wt, wt + 1, 1)  # m[tile, i, i + j] for j in 0..2r
        for i in range(n):
            oa, ob, oo = af[i].storage_offset(), bf[i].storage_offset(), out[i].storage_offset()
            # tiles 1..G-2: windows inside the plane, plain views
            m = torch.bmm(af.as_strided((g - 2, t, c), (t, 1, p), oa + t),
                          bf.as_strided((g - 2, c, wt), (t, p, 1), ob + t - r))
            out.as_strided((g - 2, t, k), (t, 1, p), oo + t).copy_(m.as_strided((g - 2, t, k), diag))
            # tiles 0 and G-1 (batch stride (G-1)·T) against their padded windows
            m = torch.bmm(af.as_strided((2, t, c), ((g - 1) * t, 1, p), oa), be[i])
            out.as_strided((2, t, k), ((g - 1) * t, 1, p), oo).copy_(m.as_strided((2, t, k), diag))
        mask = _mask(k, w, r, c, out)
        out = out.view(n, k, h, w).mul_(mask)
        ctx.save_for_backward(a, b, mask)
        ctx.geom = (r, t)
        return out

    @staticmethod
    def backward(ctx, go):
        a, b, mask = ctx.saved_tensors
        r, t = ctx.geom
        n, c, h, w = a.shape
        p, k, wt = h * w, 2 * r + 1, t + 2 * r
        g, lg = p // t, p + 2 * r
        # the masked, 1/C-scaled gradient, flat and padded by r so the reversed reads for H stay in range
        gm = go.new_zeros(n, k, lg)
        torch.mul(go, mask, out=gm[:, :, r : r + p].view(n, k, h, w))
        gmf = gm.flip(1)
        af, bf = a.view(n, c, p), b.view(n, c, p)
        edges = {side: _edge_windows(x, t, r) for side, x in enumerate((bf, af)) if ctx.needs_input_grad[side]}
        grads = (a.new_empty(n, c, p), a.new_empty(n, c, p))
        band = a.new_zeros(g, wt, t)
        band_view = (g, t, k), (wt * t, t + 1, t)  # band[tile, i + j, i] for j in 0..2r
        for i in range(n):
            srcs = (
                # M[i + j, i] = gm[j, tile + i]: ga(tile + i) = sum_j b(tile + i + j − r) gm[j, tile + i]
                gm.as_strided((g, t, k), (t, 1, lg), i * k * lg + r),
                # H[i + j, i] = gm[2r − j, tile + i + j − r]: gb(tile + i) = sum_j a(tile + i + j − r) H[i + j, i]
                gmf.as_strided((g, t, k), (t, 1, lg + 1), i * k * lg),
            )
            for side, (x, src, gx) in enumerate(zip((bf, af), srcs, grads, strict=True)):
                if not ctx.needs_input_grad[side]:
                    continue
                band.as_strided(*band_view).copy_(src)
                ox, og = x[i].storage_offset(), gx[i].storage_offset()
                gx.as_strided((g - 2, c, t), (t, p, 1), og + t).copy_(
                    torch.bmm(x.as_strided((g - 2, c, wt), (t, p, 1), ox + t - r), band[1:-1]))
                gx.as_strided((2, c, t), ((g - 1) * t, p, 1), og).copy_(torch.bmm(edges[side][i], band[:: g - 1]))
        ga, gb = (gx.view(n, c, h, w) for gx in grads)
        return (ga if ctx.needs_input_grad[0] else None), (gb if ctx.needs_input_grad[1] else None), None, None
