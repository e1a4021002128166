"""netdef building blocks against hand-computed values (correlations, warps, TF's legacy resize)."""

from __future__ import annotations

import numpy as np
import torch

from distill.teachers.netdef import deploy
from distill.teachers.netdef.blocks import correlation_1d, correlation_2d, tf_resize, warp


def test_model_size():
    assert deploy.model_size(375, 1242) == (384, 1280)
    assert deploy.model_size(64, 128) == (64, 128)


def test_correlation_1d_peaks_at_the_shift():
    g = torch.Generator().manual_seed(0)
    a = torch.randn(1, 8, 4, 60, generator=g)
    b = torch.roll(a, shifts=-5, dims=3)  # b(x - 5) = a(x): right image sees the point at x - 5
    c = correlation_1d(a, b)
    assert c.shape == (1, 81, 4, 60)
    assert int(c[0, :, :, 10:50].mean((1, 2)).argmax()) == 40 - 5
    np.testing.assert_allclose(float(c[0, 35, 2, 7]), float((a[0, :, 2, 7] ** 2).sum() / 8), rtol=1e-5)


def test_correlation_2d_channel_order():
    g = torch.Generator().manual_seed(1)
    a = torch.randn(1, 4, 30, 30, generator=g)
    b = torch.roll(a, shifts=(4, -2), dims=(2, 3))  # displacement d = (dy, dx) = (4, -2)
    c = correlation_2d(a, b)
    assert c.shape == (1, 441, 30, 30)
    iy, ix = 10 + 4 // 2, 10 - 2 // 2
    assert int(c[0, :, 10:20, 10:20].mean((1, 2)).argmax()) == iy * 21 + ix


def test_warp_zero_outside_and_exact_shift():
    img = torch.arange(12, dtype=torch.float32).reshape(1, 1, 3, 4)
    flow = torch.zeros(1, 2, 3, 4)
    flow[:, 0] = 1.0
    out = warp(img, flow)
    np.testing.assert_array_equal(out[0, 0, :, :3], img[0, 0, :, 1:])
    assert (out[0, 0, :, 3] == 0).all()
    flow[:, 0] = 0.5
    np.testing.assert_allclose(warp(img, flow)[0, 0, 0, :3], [0.5, 1.5, 2.5])


def test_tf_legacy_resize():
    x = torch.tensor([[[[0.0, 4.0]]]])
    np.testing.assert_allclose(tf_resize(x, (1, 4))[0, 0, 0], [0.0, 2.0, 4.0, 4.0])  # x_in = x_out / 2, clamped
