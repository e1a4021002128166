"""Does a student look at all four images? Two probes whose right answer is known without any GT.

A network can score well on scenes with strong priors while matching nothing: on the synthetic trees the depth
of the road and walls, and the flow of a car driving forward at a typical speed, are predictable from L1 alone.
Such a student regresses every flow towards a typical length, so a fast scene gets short flows and a slow one
long flows, and no amount of training on proxies or GT changes that. The probes feed inputs whose answer is
zero and measure how much of the ordinary estimate survives:

- ``static_flow``: the pair (L1, R1, L1, R1), a car that did not move. The flow is 0 everywhere, so a student that
  correlates L1 with L2 predicts almost none; one that ignores L2 predicts its usual flow (ratio near 1).
- ``same_view_d1``: R1 replaced by L1, a stereo rig with no baseline. D1 is 0 everywhere; a student that
  correlates L1 with R1 predicts almost none, a monocular one its usual depth (ratio near 1).

Each is mean |estimate on the probe| / mean |ordinary estimate| over the pixels, so 0 is ideal and 1 means the
second view is ignored.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import torch

from distill.labels.shard import IMAGE_KEYS
from distill.student.inference import to_tensor

PROBES = ("static_flow", "same_view_d1")


def _mean_abs(x: torch.Tensor) -> float:
    return float(x.abs().mean())


@torch.no_grad()
def view_reliance(model: torch.nn.Module, pairs: Sequence[Mapping[str, np.ndarray]]) -> dict[str, float]:
    """The two probe ratios pooled over ``pairs`` (each {l1, r1, l2, r2}: H×W×3 uint8 RGB).

    Returns {"static_flow": Σ|flow(L1,R1,L1,R1)| / Σ|flow(L1,R1,L2,R2)|,
             "same_view_d1": Σ|D1(L1,L1,L2,R2)| / Σ|D1(L1,R1,L2,R2)|}, sums over every pixel of every pair.
    The model runs in eval mode on the device of its weights and is put back in its previous mode.
    """
    was_training = model.training
    model.eval()
    device = next(model.parameters()).device
    sums = {"flow": 0.0, "static_flow": 0.0, "d1": 0.0, "same_view_d1": 0.0}
    for pair in pairs:
        l1, r1, l2, r2 = (to_tensor(pair[k], device) for k in IMAGE_KEYS)
        ordinary = model.predict(l1, r1, l2, r2)
        sums["flow"] += _mean_abs(ordinary["flow"])
        sums["d1"] += _mean_abs(ordinary["d1"])
        sums["static_flow"] += _mean_abs(model.predict(l1, r1, l1, r1)["flow"])
        sums["same_view_d1"] += _mean_abs(model.predict(l1, l1, l2, r2)["d1"])
    model.train(was_training)
    return {"static_flow": sums["static_flow"] / max(sums["flow"], 1e-12),
            "same_view_d1": sums["same_view_d1"] / max(sums["d1"], 1e-12)}
