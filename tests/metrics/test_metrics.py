"""Devkit-exact metrics: the official eval case to the printed digit, and hand-computed unit cases."""

from __future__ import annotations

import json

import numpy as np
import pytest

from distill.metrics import (
    Counts,
    devkit_accumulate,
    devkit_rates,
    disp_outliers,
    evaluate_dirs,
    evaluate_sample,
    flow_outliers,
    format_stats_line,
    ft3d_epe,
    ft3d_mean,
    interpolate_disparity,
    interpolate_flow,
    write_stats,
)

N = np.nan


# --- the official devkit's numbers on real GT (A/eval_case) -------------------------------------------


@pytest.fixture(scope="module")
def eval_case(kitti_a):
    case = kitti_a / "eval_case"
    return case, evaluate_dirs(kitti_a / "training", case / "pred", case / "obj_map_synthetic")


def test_eval_case_counters_match_devkit(eval_case):
    case, result = eval_case
    expected = json.loads((case / "expected_counts.json").read_text())
    # The devkit ran on the sequences renumbered 000000.. in ascending order: ours keep their ids.
    mapping = expected["devkit_index_to_sequence"]
    assert [int(v[:6]) for _, v in sorted(mapping.items())] == list(result.sequences) == [2, 3]
    assert set(result.metrics) == set(expected["counts"])
    pooled = result.pooled
    for metric, counts in expected["counts"].items():
        assert pooled[metric].to_dict() == counts, metric


def test_eval_case_stats_files_match_devkit(eval_case, tmp_path):
    case, result = eval_case
    written = write_stats(result, tmp_path)
    assert len(written) == 8
    for path in written:
        want = (case / "expected_devkit_stats" / path.name).read_text()
        assert path.read_text() == want, path.name


def test_eval_case_headline_numbers(eval_case):
    _, result = eval_case
    assert f"{result.rates('disp_occ_0')['all']:f}" == "0.410840"
    assert f"{result.rates('scene_flow_occ')['all']:f}" == "0.627291"
    # SF density quirk: disp_0 is dense, so SF density is 1 although disp_1 and flow cover only ~70 %.
    assert result.rates("scene_flow_occ")["density"] == 1.0
    assert 0.69 < result.rates("flow_occ")["density"] < 0.71


# --- interpolateBackground --------------------------------------------------------------------------


def _disp(rows):
    a = np.array(rows, dtype=np.float32)
    return a, ~np.isnan(a)


def test_interior_runs_take_min_of_neighbours():
    d, v = _disp([[5, N, N, 3, N, 8]])
    assert interpolate_disparity(d, v).tolist() == [[5, 3, 3, 3, 3, 8]]


def test_row_ends_copy_first_and_last_valid():
    d, v = _disp([[N, N, 4, N, 6, N, N]])
    assert interpolate_disparity(d, v).tolist() == [[4, 4, 4, 4, 6, 6, 6]]


def test_columns_extrapolate_top_and_bottom_but_not_between():
    d, v = _disp([[N, N, N], [1, N, 2], [N, N, N], [7, 7, N], [N, N, N]])
    out = interpolate_disparity(d, v)
    # Row 1 fills to [1, 1, 2]; row 3 to [7, 7, 7]; rows 0 and 4 copy them. Row 2 lies between two
    # non-empty rows: the devkit only extrapolates columns at the top and bottom, so it stays −1.
    assert out.tolist() == [[1, 1, 2], [1, 1, 2], [-1, -1, -1], [7, 7, 7], [7, 7, 7]]


def test_all_invalid_stays_minus_one_and_zero_flow():
    d = np.full((3, 4), 9.0, np.float32)
    none = np.zeros((3, 4), bool)
    assert (interpolate_disparity(d, none) == -1).all()
    f, ok = interpolate_flow(np.full((3, 4, 2), 9.0, np.float32), none)
    assert (f == 0).all() and not ok.any()


def test_flow_components_take_their_own_min():
    f = np.zeros((1, 3, 2), np.float32)
    f[0, 0] = (1, 5)
    f[0, 2] = (3, 2)
    out, ok = interpolate_flow(f, np.array([[True, False, True]]))
    assert out[0, 1].tolist() == [1, 2] and ok.all()


def _reference_interpolation(d, valid):
    """A direct transcription of io_disp.h interpolateBackground (per-pixel loops; tests only)."""
    d = np.where(valid, d, -1).astype(np.float32)
    h, w = d.shape
    for v in range(h):
        count = 0
        for u in range(w):
            if d[v, u] >= 0:
                if count >= 1:
                    u1, u2 = u - count, u - 1
                    if u1 > 0 and u2 < w - 1:
                        d[v, u1 : u2 + 1] = min(d[v, u1 - 1], d[v, u2 + 1])
                count = 0
            else:
                count += 1
        for u in range(w):
            if d[v, u] >= 0:
                d[v, :u] = d[v, u]
                break
        for u in range(w - 1, -1, -1):
            if d[v, u] >= 0:
                d[v, u + 1 :] = d[v, u]
                break
    for u in range(w):
        for v in range(h):
            if d[v, u] >= 0:
                d[:v, u] = d[v, u]
                break
        for v in range(h - 1, -1, -1):
            if d[v, u] >= 0:
                d[v + 1 :, u] = d[v, u]
                break
    return d


@pytest.mark.parametrize("density", [0.05, 0.3, 0.7, 0.97])
def test_vectorised_interpolation_equals_devkit_loops(density):
    rng = np.random.default_rng(int(density * 100))
    d = rng.uniform(1, 100, (23, 37)).astype(np.float32)
    valid = rng.random((23, 37)) < density
    valid[5] = False  # an empty interior row
    np.testing.assert_array_equal(interpolate_disparity(d, valid), _reference_interpolation(d, valid))


# --- outlier thresholds -----------------------------------------------------------------------------


def test_ratio_is_float32_compared_with_double():
    # |Δ| = 4 on d_gt = 80: exactly 5 %. In float32 4/80 rounds to 0.0500000007 > 0.05 (double): an outlier
    # for the devkit. Exact arithmetic, or comparing with float32(0.05), would say "not an outlier".
    err, _ = disp_outliers(np.array([80.0, 80.0, 40.0]), np.array([84.0, 83.9, 43.0]))
    assert err.tolist() == [True, False, False]  # 43-40 = 3 is not > 3
    ferr, _ = flow_outliers(np.array([[[80.0, 0.0]]]), np.array([[[84.0, 0.0]]]))
    assert ferr.tolist() == [[True]]


def test_zero_gt_flow_is_outlier_iff_distance_above_3():
    gt = np.zeros((1, 4, 2), np.float32)
    est = np.array([[[3.1, 0.0], [2.9, 0.0], [0.0, 0.0], [3.0, 0.0]]], np.float32)
    err, dist = flow_outliers(gt, est)
    assert err.tolist() == [[True, False, False, False]]  # a distance of exactly 3 px is not > 3
    np.testing.assert_allclose(dist, [[3.1, 2.9, 0.0, 3.0]], rtol=1e-6)


def test_prediction_without_validity_counts_every_pixel_as_an_estimate():
    """valid None = dense: the same counters as an all-True mask, for disparity and flow."""
    d_gt = (np.array([[10.0, 20.0, 30.0]], np.float32), np.array([[True, True, False]]))
    f_gt = (np.zeros((1, 3, 2), np.float32), np.ones((1, 3), bool))
    d = np.array([[10.0, 30.0, 5.0]], np.float32)
    f = np.array([[[0.0, 0.0], [4.0, 0.0], [0.0, 1.0]]], np.float32)
    gt = {"disp_occ_0": d_gt, "disp_occ_1": d_gt, "flow_occ": f_gt}
    dense = evaluate_sample(gt, {"disp_0": (d, None), "disp_1": (d, None), "flow": (f, None)})
    ones = np.ones((1, 3), bool)
    masked = evaluate_sample(gt, {"disp_0": (d, ones), "disp_1": (d, ones), "flow": (f, ones)})
    assert dense == masked
    assert (dense["flow_occ"].err_all, dense["flow_occ"].px_all, dense["flow_occ"].px_all_est) == (1, 3, 3)
    assert (dense["disp_occ_0"].err_all, dense["disp_occ_0"].px_all) == (1, 2)


def _gt(d0, d1, f, valid):
    return {
        "disp_occ_0": (d0, valid), "disp_occ_1": (d1, valid), "flow_occ": (f, valid),
    }  # fmt: skip


def test_scene_flow_rule_and_density_quirk():
    # 1×4 image. GT valid on pixels 0..2 for D1/D2, flow GT invalid at pixel 2: SF counts pixels 0 and 1.
    d_gt = np.full((1, 4), 50.0, np.float32)
    f_gt = np.zeros((1, 4, 2), np.float32)
    v_d = np.array([[True, True, True, False]])
    v_f = np.array([[True, True, False, False]])
    gt = {"disp_occ_0": (d_gt, v_d), "disp_occ_1": (d_gt, v_d), "flow_occ": (f_gt, v_f)}
    d0 = np.full((1, 4), 50.0, np.float32)
    d1 = np.array([[50, 60, 60, 50]], np.float32)  # D2 outlier on pixels 1 and 2
    f = np.zeros((1, 4, 2), np.float32)
    pred = {
        "disp_0": (d0, np.array([[True, False, True, True]])),  # missing at 1: filled with min(50, 50) = 50
        "disp_1": (d1, np.ones((1, 4), bool)),
        "flow": (f, np.array([[False, False, False, True]])),  # sparse: SF "est" ignores this
    }
    c = evaluate_sample(gt, pred, obj_map=np.array([[0, 1, 0, 0]]))
    assert c["disp_occ_1"] == Counts(1, 2, 1, 2, 1, 1, 1, 1, 2, 3, 2, 3)
    assert c["flow_occ"] == Counts(0, 1, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0)
    # SF: pixels 0 (bg, ok) and 1 (fg, D2 outlier); est uses disp_0's validity only (pixel 1 missing).
    assert c["scene_flow_occ"] == Counts(0, 1, 0, 1, 1, 1, 0, 0, 1, 2, 0, 1)
    assert c["scene_flow_occ"].rates()["density"] == 0.5
    assert "scene_flow_noc" not in c and "disp_noc_0" not in c


def test_no_obj_map_means_all_background():
    d = np.array([[10.0, 10.0]], np.float32)
    v = np.ones((1, 2), bool)
    c = evaluate_sample({"disp_occ_0": (d, v)}, {"disp_0": (d + np.float32(5.0), v)})["disp_occ_0"]
    assert c == Counts(2, 2, 2, 2, 0, 0, 0, 0, 2, 2, 2, 2)


def test_counts_pool_and_devkit_float32_sums():
    a, b = Counts(err_all=1, px_all=2**24), Counts(err_all=1, px_all=1)
    assert (a + b).px_all == 2**24 + 1 and sum([a, b]) == a + b
    # The devkit accumulates in float: 2**24 + 1 is not representable and rounds back to 2**24.
    assert devkit_accumulate([a, b])[9] == 2**24
    assert devkit_rates([a, b])["all"] == float(np.float32(2) / np.float32(2**24))
    assert format_stats_line(Counts(1, 3, 0, 0, 0, 0, 0, 0, 1, 3, 1, 2).rates()) == (
        "0.333333 0.000000 0.000000 0.000000 0.333333 0.500000 0.666667 \n"
    )


def test_torch_tensors_are_accepted():
    torch = pytest.importorskip("torch")
    d = torch.tensor([[10.0, 20.0]])
    v = torch.ones(1, 2, dtype=torch.bool)
    c = evaluate_sample({"disp_occ_0": (d, v)}, {"disp_0": (d * 2, v)})["disp_occ_0"]
    assert (c.err_all, c.px_all) == (2, 2)


def test_ft3d_epe_unmasked_and_bad_at_3px():
    gt = {"d1": np.zeros((2, 2), np.float32), "flow": np.zeros((2, 2, 2), np.float32)}
    pred = {"d1": np.array([[1, 3], [0, 0]], np.float32), "flow": np.zeros((2, 2, 2), np.float32)}
    pred["flow"][0, 0] = (3, 4)
    out = ft3d_epe(pred, gt)
    assert out == {"epe_d1": 1.0, "bad_d1": 0.25, "epe_flow": 1.25, "bad_flow": 0.25}
    assert ft3d_mean([out, {k: 0.0 for k in out}])["epe_flow"] == 0.625


def test_epe_pools_pixel_weighted():
    from distill.metrics.outliers import EpeSum

    pooled = EpeSum(6.0, 3) + EpeSum(2.0, 1)  # image means 2 px and 2 px over 3 and 1 pixels
    assert (pooled.total, pooled.n, pooled.mean) == (8.0, 4, 2.0)
    assert EpeSum(3.0, 4).mean == 0.75 and np.isnan(EpeSum().mean)
