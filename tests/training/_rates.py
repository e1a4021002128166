"""KITTI 2015 outlier rates of a dense prediction, written out from the benchmark's definition (docs/evaluation.md).

Independent of ``distill.metrics`` (no interpolation: every predicted pixel must be valid), so tests can check the
project's scores against it. A pixel is a D1 / D2 outlier when its error exceeds 3 px *and* 5 % of the GT value,
an Fl outlier when its end-point error exceeds 3 px and 5 % of the GT flow's length, an SF outlier when it is any
of the three (over pixels with all three GT). Rates are in % of the GT-valid pixels, pooled over the samples.
"""

from __future__ import annotations

import numpy as np

from distill.labels.kitti_png import read_disp_png, read_flow_png


def _outlier(err: np.ndarray, ref: np.ndarray) -> np.ndarray:
    err, ref = err.astype(np.float64), ref.astype(np.float64)
    return (err > 3.0) & (err > 0.05 * ref)


def rates(samples) -> dict[str, float]:
    """samples: (gt folder → file, prediction {"d1", "d2", "flow"} dense px arrays) → {"D1-all": %, ..., "SF-noc"}."""
    bad: dict[str, int] = {}
    total: dict[str, int] = {}
    for gt, pred in samples:
        for kind, suffix in (("occ", "all"), ("noc", "noc")):
            d1, v1 = read_disp_png(gt[f"disp_{kind}_0"])
            d2, v2 = read_disp_png(gt[f"disp_{kind}_1"])
            fl, vf = read_flow_png(gt[f"flow_{kind}"])
            o1 = _outlier(np.abs(pred["d1"] - d1), np.abs(d1))
            o2 = _outlier(np.abs(pred["d2"] - d2), np.abs(d2))
            of = _outlier(np.hypot(*(pred["flow"] - fl).transpose(2, 0, 1)), np.hypot(*fl.transpose(2, 0, 1)))
            for name, out, valid in (("D1", o1, v1), ("D2", o2, v2), ("Fl", of, vf),
                                     ("SF", o1 | o2 | of, v1 & v2 & vf)):
                key = f"{name}-{suffix}"
                bad[key] = bad.get(key, 0) + int((out & valid).sum())
                total[key] = total.get(key, 0) + int(valid.sum())
    return {k: 100.0 * bad[k] / total[k] for k in bad}
