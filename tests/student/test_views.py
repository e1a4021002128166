"""distill.student.views: the probes tell a student that matches its views from one that reads L1 alone."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from distill.student.views import view_reliance


class _Net(nn.Module):
    """A stand-in with DWARF.predict's signature: flow and D1 from L1 alone (``matching=False``) or from the
    difference of L1 with L2 and with R1 (``matching=True``: zero on identical views)."""

    def __init__(self, matching: bool) -> None:
        super().__init__()
        self.w = nn.Parameter(torch.ones(()))
        self.matching = matching

    def predict(self, l1, r1, l2, r2):
        if self.matching:
            flow, d1 = (l2 - l1)[:, :2] * self.w, (r1 - l1)[:, :1].abs() * self.w
        else:
            flow, d1 = l1[:, :2] * self.w, l1[:, :1] * self.w
        return {"flow": flow, "d1": d1, "d2": d1}


def _pairs(n=2, seed=0):
    rng = np.random.default_rng(seed)
    return [{k: rng.integers(0, 256, (16, 24, 3), dtype=np.uint8) for k in ("l1", "r1", "l2", "r2")} for _ in range(n)]


@pytest.mark.parametrize(("matching", "expected"), [(False, 1.0), (True, 0.0)])
def test_probe_ratios_of_a_monocular_and_a_matching_net(matching, expected):
    net = _Net(matching).train()
    got = view_reliance(net, _pairs())
    assert got == pytest.approx({"static_flow": expected, "same_view_d1": expected}, abs=1e-6)
    assert net.training  # the caller's mode is restored
