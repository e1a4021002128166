"""The benchmarks' alternative correlations (benchmarks/corr_impls/alternatives.py) against the float64 loop
reference, plus gradcheck: their measured figures are only comparable if they compute the same volume."""

from __future__ import annotations

import pytest
import torch

from benchmarks.corr_impls import IMPLS
from distill.student.corr import IMPLS as MODEL_IMPLS
from tests.student._corr_reference import reference_correlation

ALTERNATIVES = ("unfold", "grouped")  # eager; ``compiled`` and ``kernel`` have their own tests


def _pair(*shape, seed: int):
    g = torch.Generator().manual_seed(seed)
    return tuple(torch.randn(*shape, generator=g, dtype=torch.float64, requires_grad=True) for _ in range(2))


def test_registry_holds_the_model_impls_and_the_alternatives():
    assert set(IMPLS) == {*MODEL_IMPLS, "unfold", "grouped", "compiled", "kernel"}


@pytest.mark.parametrize("impl", ALTERNATIVES)
@pytest.mark.parametrize("rx,ry", [(4, 0), (4, 4), (2, 1)])
def test_values_match_reference(impl, rx, ry):
    a, b = (t.detach() for t in _pair(2, 3, 5, 7, seed=0))
    torch.testing.assert_close(IMPLS[impl](a, b, rx, ry), reference_correlation(a, b, rx, ry), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("impl", ALTERNATIVES)
def test_gradcheck(impl):
    a, b = _pair(1, 2, 4, 5, seed=1)
    assert torch.autograd.gradcheck(lambda x, y: IMPLS[impl](x, y, 2, 1), (a, b))


def test_compiled_matches_reference_and_gradchecks():
    """One torch.compile per (rx, ry): the 1D layer's values, and a small 2D layer's values and gradients."""
    a, b = _pair(1, 3, 5, 7, seed=4)
    for rx, ry in ((4, 0), (2, 1)):
        want = reference_correlation(a.detach(), b.detach(), rx, ry)
        torch.testing.assert_close(IMPLS["compiled"](a, b, rx, ry), want, rtol=1e-12, atol=1e-12)
    assert torch.autograd.gradcheck(lambda x, y: IMPLS["compiled"](x, y, 2, 1), (a, b))
