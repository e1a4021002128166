"""distill.student.corr.forced_impl: the correlations asked for no implementation run the forced function for the
duration (the 1D layers, or every layer), those asked for one keep it, and the default comes back on exit."""

from __future__ import annotations

import torch

from distill.student.corr import corr1d, corr2d, correlation, forced_impl


def _inputs():
    g = torch.Generator().manual_seed(0)
    return torch.rand(1, 4, 6, 8, generator=g), torch.rand(1, 4, 6, 8, generator=g)


def test_forced_impl_reroutes_the_default_correlations_only_while_entered():
    a, b = _inputs()
    calls = []

    def shift(a, b, rx, ry):  # a forced function may run one of the model's implementations
        calls.append((rx, ry))
        return correlation(a, b, rx, ry, "shift")

    one, two = corr1d(a, b, 2), corr2d(a, b, 2)
    with forced_impl(shift):
        torch.testing.assert_close(corr1d(a, b, 2), one)
        torch.testing.assert_close(corr2d(a, b, 2), two)
        corr1d(a, b, 2, impl="band")  # asked for one: not forced
    assert calls == [(2, 0)]  # the 1D layer only
    with forced_impl(shift, all_layers=True):
        corr2d(a, b, 2)
        with forced_impl(lambda a, b, rx, ry: torch.zeros(1)):
            assert corr1d(a, b, 2).shape == (1,)
        corr1d(a, b, 1)  # the outer one again
    assert calls == [(2, 0), (2, 2), (1, 0)]
    corr1d(a, b, 2)
    assert len(calls) == 3  # gone on exit
