"""Colour maps and devkit error images: hand-checked pixels."""

from __future__ import annotations

import numpy as np

from distill.viz.colors import LOG_COLORS, disp_error_image, disp_to_color, flow_error_image, flow_to_color


def test_flow_wheel_white_at_zero_red_to_the_right_black_when_missing():
    f = np.zeros((1, 3, 2), np.float32)
    f[0, 1] = (5, 0)
    img = flow_to_color(f, max_flow=5, valid=np.array([[True, True, False]]))
    assert img[0, 0].tolist() == [255, 255, 255]
    assert img[0, 1, 0] == 255 and img[0, 1, 1] == 0  # +u is red in the Middlebury wheel
    assert img[0, 2].tolist() == [0, 0, 0]
    up = flow_to_color(np.array([[[0.0, -5.0]]]), max_flow=5)  # −v (up) is blue-ish/violet
    assert up[0, 0, 2] > 200 and up[0, 0, 1] < 60


def test_middlebury_wheel_as_colorcode_cpp_rounds_it():
    from distill.viz.colors import _WHEEL

    assert _WHEEL.shape == (55, 3)
    assert _WHEEL[0].tolist() == [255, 0, 0] and _WHEEL[15].tolist() == [255, 255, 0]
    assert _WHEEL[16].tolist() == [213, 255, 0]  # a falling channel: 255 - floor(255 * 1 / 6), not floor(212.5)
    assert _WHEEL[26].tolist() == [0, 232, 255] and _WHEEL[54].tolist() == [255, 0, 43]


def test_painted_is_the_error_images_coloured_pixels():
    from distill.viz.colors import painted

    valid = np.zeros((6, 7), bool)
    valid[0, 0] = valid[3, 3] = True  # a border pixel paints nothing
    img = disp_error_image(np.ones((6, 7), np.float32), np.ones((6, 7), np.float32), valid)
    assert (painted(valid) == img.any(axis=-1)).all() and painted(valid).sum() == 9


def test_disp_colours_black_to_white_and_missing_black():
    d = np.array([[0.0, 50.0, 100.0, 7.0]], np.float32)
    img = disp_to_color(d, valid=np.array([[True, True, True, False]]))
    assert img[0, 0].tolist() == [0, 0, 0] and img[0, 3].tolist() == [0, 0, 0]
    assert min(img[0, 2]) >= 254  # the maximum maps to white
    assert img.dtype == np.uint8 and img.shape == (1, 4, 3)


def test_error_image_log_colours_and_devkit_painting_order():
    gt = np.full((5, 5), 10.0, np.float32)
    est = gt.copy()
    est[2, 2] = 20.0  # n_err = min(10/3, 20·10/10) = 3.33 → bin [2, 4)
    valid = np.ones((5, 5), bool)
    img = disp_error_image(est, gt, valid)
    good, bad = LOG_COLORS[0, 2:].tolist(), LOG_COLORS[6, 2:].tolist()
    # Every source pixel paints its 3×3 block in raster order, so the bad pixel's own colour is painted
    # over by later neighbours; it survives only at (1, 1), whose last painter is (2, 2).
    assert img[1, 1].tolist() == bad
    assert (img.reshape(-1, 3) == bad).all(axis=1).sum() == 1
    assert img[2, 2].tolist() == good and img[0, 0].tolist() == good and img[4, 4].tolist() == good
    noc = valid.copy()
    noc[2, 2] = False  # outside noc: half brightness, truncated like (uint8)(c * 0.5)
    assert disp_error_image(est, gt, valid, noc)[1, 1].tolist() == [c // 2 for c in map(int, bad)]


def test_flow_error_image_interpolates_first():
    gt = np.zeros((4, 6, 2), np.float32)
    est = np.zeros((4, 6, 2), np.float32)
    est_valid = np.zeros((4, 6), bool)
    est_valid[:, 0] = True
    est[:, 0] = (10, 0)  # extrapolated across each row: error 10 everywhere, n_err = min(3.33, inf)
    img = flow_error_image(est, gt, np.ones((4, 6), bool), est_valid=est_valid)
    assert (img[1:3, 1:5] == LOG_COLORS[6, 2:]).all()
