"""benchmarks/flow_errors.py: the per-magnitude flow statistics on hand-made fields."""

from __future__ import annotations

import numpy as np

from benchmarks.flow_errors import bin_stats, summarise


def test_bins_count_outliers_length_and_across_errors():
    gt = np.zeros((2, 4, 2), np.float32)
    gt[0, :, 0] = 1.0  # row 0: 1 px to the right (bin 0-2)
    gt[1, :, 0] = 8.0  # row 1: 8 px to the right (bin 5-10)
    est = gt.copy()
    est[1, :2, 0] = 4.0  # half of row 1 at half the length: EPE 4 px, an outlier (> 3 px and > 5 %)
    est[1, 2:, 1] = 2.0  # the other half 2 px off across: EPE 2 px, not an outlier
    valid = np.ones((2, 4), bool)
    valid[0, 0] = False
    rows = summarise(bin_stats(est, gt, valid))
    assert [r["bin_px"] for r in rows][:3] == [[0.0, 2.0], [2.0, 5.0], [5.0, 10.0]]
    assert rows[0]["share_%"] == 100 * 3 / 7 and rows[0]["outliers_%"] == 0.0 and rows[0]["epe_px"] == 0.0
    assert rows[0]["length_ratio"] == 1.0
    b = rows[2]
    assert b["share_%"] == 100 * 4 / 7 and b["outliers_%"] == 50.0
    assert abs(b["epe_px"] - 3.0) < 1e-6 and abs(b["length_ratio"] - 0.75) < 1e-6 and abs(b["across_px"] - 1.0) < 1e-6
    assert rows[1]["share_%"] == 0.0 and rows[1]["epe_px"] == 0.0  # an empty bin reads 0, not NaN
