"""Correlation layers against a float64 loop reference, plus gradcheck, for every implementation the model has
(the benchmarks' alternatives: tests/benchmarks/)."""

from __future__ import annotations

import pytest
import torch

from distill.student.corr import IMPLS, corr1d, corr2d, corr3d, correlation, default_impl
from distill.student.corr_rows import corr1d_rows, row_tile
from tests.student._corr_reference import reference_correlation as _reference


@pytest.mark.parametrize("impl", IMPLS)
@pytest.mark.parametrize("rx,ry", [(4, 0), (4, 4), (2, 1)])
def test_values_match_reference(impl, rx, ry):
    g = torch.Generator().manual_seed(0)
    a = torch.randn(2, 3, 5, 7, generator=g, dtype=torch.float64)
    b = torch.randn(2, 3, 5, 7, generator=g, dtype=torch.float64)
    torch.testing.assert_close(correlation(a, b, rx, ry, impl), _reference(a, b, rx, ry), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("c", [9, 16])  # both band tilings: 4×4 below 16 channels, 8×8 from 16
def test_band_tiles_cover_the_image(c):
    g = torch.Generator().manual_seed(4)
    a = torch.randn(1, c, 13, 19, generator=g, dtype=torch.float64)  # not multiples of either tile
    b = torch.randn(1, c, 13, 19, generator=g, dtype=torch.float64)
    torch.testing.assert_close(correlation(a, b, 2, 2, "band"), _reference(a, b, 2, 2), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("n,c,h,w,r", [(2, 3, 4, 8, 4), (1, 5, 3, 16, 2), (3, 2, 6, 10, 3)])
def test_rows_matches_reference_and_gradchecks(n, c, h, w, r):
    """The flat-row tiling: row ends inside tiles (masked), the padded first/last tiles, batch > 1."""
    assert row_tile(h, w, r) is not None  # these shapes take the tiled path, not the band fallback
    g = torch.Generator().manual_seed(5)
    a = torch.randn(n, c, h, w, generator=g, dtype=torch.float64, requires_grad=True)
    b = torch.randn(n, c, h, w, generator=g, dtype=torch.float64, requires_grad=True)
    torch.testing.assert_close(corr1d_rows(a, b, r), _reference(a.detach(), b.detach(), r, 0), rtol=1e-12, atol=1e-12)
    assert torch.autograd.gradcheck(lambda x, y: corr1d_rows(x, y, r), (a, b))
    # one side only, and a non-contiguous input (a channel slice): the other gradient is not computed
    wide = torch.randn(n, c + 2, h, w, generator=g, dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda y: corr1d_rows(wide[:, 1:-1], y, r), (b,))


def test_rows_falls_back_when_no_tile_fits():
    assert row_tile(5, 7, 4) is None and row_tile(2, 8, 4) == 4  # 35 has no listed divisor; 16 = 4 tiles of 4
    a, b = torch.randn(2, 1, 3, 5, 7, dtype=torch.float64).unbind(0)
    with pytest.raises(ValueError, match="no row tile fits"):
        corr1d_rows(a, b, 4)
    torch.testing.assert_close(correlation(a, b, 4, 0, "rows"), _reference(a, b, 4, 0), rtol=1e-12, atol=1e-12)


def test_channel_layout_dy_outer():
    # b = a shifted right by 2 px and down by 1: the peak is at dy=+1, dx=+2 -> index (1+4)*9 + (2+4) = 51.
    # seeded and 32 channels: with 8 unseeded channels a random cross term could beat mean(a²) (a flaky test)
    a = torch.randn(1, 32, 12, 12, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    b = torch.zeros_like(a)
    b[:, :, 1:, 2:] = a[:, :, :-1, :-2]
    out = corr2d(a, b)
    assert out[0, :, 5, 5].argmax().item() == 51
    assert corr1d(a, torch.roll(a, -3, -1))[0, :, 4, 4].argmax().item() == 4 - 3


@pytest.mark.parametrize("impl", IMPLS)
def test_gradcheck(impl):
    g = torch.Generator().manual_seed(1)
    a = torch.randn(1, 2, 4, 5, generator=g, dtype=torch.float64, requires_grad=True)
    b = torch.randn(1, 2, 4, 5, generator=g, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda x, y: correlation(x, y, 2, 1, impl), (a, b))


@pytest.mark.parametrize("rz", [0, 1, 2])
def test_corr3d_depth_shift(rz):
    g = torch.Generator().manual_seed(2)
    c1 = torch.randn(1, 9, 6, 6, generator=g, dtype=torch.float64, requires_grad=True)
    c2 = torch.randn(1, 9, 6, 6, generator=g, dtype=torch.float64, requires_grad=True)
    out = corr3d(c1, c2, radius=2, rz=rz)
    assert out.shape == (1, 25 * (2 * rz + 1), 6, 6)
    for i, h in enumerate(range(-rz, rz + 1)):
        shifted = torch.zeros_like(c2)
        for d in range(9):  # channel d of c1 meets channel d+h of c2, zero fill, mean over all 9
            if 0 <= d + h < 9:
                shifted[:, d] = c2[:, d + h]
        torch.testing.assert_close(out[:, 25 * i : 25 * (i + 1)], _reference(c1, shifted, 2, 2))
    if rz > 1:
        return
    small = (c1[:, :4, :3, :3].detach().requires_grad_(), c2[:, :4, :3, :3].detach().requires_grad_())
    assert torch.autograd.gradcheck(lambda x, y: corr3d(x, y, radius=1, rz=rz), small)
    with pytest.raises(ValueError):
        corr3d(c1, c2, rz=-1)


def test_default_is_rows_for_nchw_1d_and_band_otherwise():
    assert default_impl(0) == "rows" and default_impl(4) == "band"
    assert default_impl(0, channels_last=True) == "band" == default_impl(4, channels_last=True)


def test_unknown_impl_names_the_known_ones():
    a = torch.zeros(1, 2, 3, 4)
    with pytest.raises(ValueError, match=r"unknown correlation impl 'kernel'.*'naive', 'shift', 'band', 'rows'"):
        correlation(a, a, 1, 0, "kernel")
