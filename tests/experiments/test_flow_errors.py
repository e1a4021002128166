"""experiments/flow_errors/flow_errors.py: the per-magnitude flow statistics on hand-made fields."""

from __future__ import annotations

import numpy as np

from experiments.flow_errors.flow_errors import band_stats, bin_stats, crop_coverage, summarise, summarise_bands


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


def test_bands_count_outliers_where_they_lie():
    gt = np.zeros((4, 5, 2), np.float32)
    est = gt.copy()
    est[3, :, 0] = 4.0  # the bottom row wrong by 4 px everywhere: outliers
    est[:, 0, 1] = 4.0  # and the left column
    valid = np.ones((4, 5), bool)
    valid[0, 0] = False
    rows, cols = band_stats(est, gt, valid, bands=(2, 5))
    assert rows.tolist() == [[9.0, 1.0], [10.0, 6.0]]  # rows 0-1: (1,0) only; rows 2-3: (2,0) + the bottom row's 5
    assert cols.tolist() == [[3.0, 3.0], [4.0, 1.0], [4.0, 1.0], [4.0, 1.0], [4.0, 1.0]]
    r = summarise_bands(rows, crop_coverage(4, 2))
    assert r[0]["span_px"] == [0, 2] and abs(r[1]["outliers_%"] - 60.0) < 1e-9
    assert abs(r[0]["share_%"] - 100 * 9 / 19) < 1e-9 and r[0]["crop_coverage"] == (1 / 3 + 2 / 3) / 2


def test_crop_coverage_of_uniform_windows():
    c = crop_coverage(128, 64)  # 65 offsets; row 0 and row 127 lie in one window each, rows 63-64 in 64 of them
    assert c[0] == c[127] == 1 / 65 and c[63] == c[64] == 64 / 65 and abs(c[100] - 28 / 65) < 1e-12
    assert crop_coverage(4, 4).tolist() == [1.0] * 4 and crop_coverage(3, 8).tolist() == [1.0] * 3
    # brute force: count the windows holding each index
    size, crop = 10, 4
    hits = np.zeros(size)
    for o in range(size - crop + 1):
        hits[o:o + crop] += 1
    assert np.allclose(crop_coverage(size, crop), hits / (size - crop + 1))
