"""A rendered synthetic pair with its dense GT (distill.synth), and Spearman's rank correlation in numpy."""

from __future__ import annotations

from functools import lru_cache

import numpy as np


@lru_cache(maxsize=2)
def synth_pair(width: int = 416, height: int = 128, seed: int = 5, t: int = 4):
    """((L1, R1, L2, R2) each 1×H×W×3 uint8, PairGT) of frame t → t+1 of a noisy synthetic sequence."""
    from distill.synth import SynthConfig
    from distill.synth.gt import pair_gt
    from distill.synth.sequence import Sequence

    s = Sequence.build(SynthConfig(sequences=1, width=width, height=height, frames=12, seed=seed), 0)
    rng = np.random.default_rng(seed)
    (l1, r1), (l2, r2) = s.render(t, rng), s.render(t + 1, rng)
    gt = pair_gt(s.scene, s.faces.obj, s.rig, t, l1, r1, l2, r2)
    return tuple(v.image[None] for v in (l1, r1, l2, r2)), gt


def gt_error(labels, gt, c: str) -> tuple[np.ndarray, np.ndarray]:
    """(|label − GT| px per pixel, mask of pixels with GT) for component c; invalid labels count with value 0."""
    truth = getattr(gt, c)
    has = np.isfinite(truth).all(-1) if c == "flow" else np.isfinite(truth) & (truth > 0)
    err = np.abs(np.nan_to_num(labels.get(c) - truth))
    return (np.linalg.norm(err, axis=-1) if c == "flow" else err), has


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman's rank correlation of two 1-D samples (average ranks for ties)."""

    def ranks(x: np.ndarray) -> np.ndarray:
        order = np.argsort(x, kind="stable")
        r = np.empty(len(x), np.float64)
        r[order] = np.arange(len(x))
        _, inv, counts = np.unique(x, return_inverse=True, return_counts=True)
        sums = np.bincount(inv, weights=r)
        return (sums / counts)[inv]

    return float(np.corrcoef(ranks(np.ravel(a)), ranks(np.ravel(b)))[0, 1])
