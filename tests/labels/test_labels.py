"""Labels.validate: the contract on valid pixels only, on the fast (whole map clean) and the masked path."""

from __future__ import annotations

import numpy as np
import pytest

from distill.labels.schema import LabelError, Labels


def _labels(**over) -> Labels:
    h, w = 4, 6
    d = np.full((h, w), 3.0, np.float32)
    flow = np.zeros((h, w, 2), np.float32)
    valid = {c: np.ones((h, w), bool) for c in ("d1", "d2", "flow")}
    kw = {"d1": d, "d2": d.copy(), "flow": flow, "valid": valid}
    kw.update(over)
    return Labels(**kw)


def test_clean_labels_pass_and_bad_values_on_invalid_pixels_are_ignored():
    assert _labels().validate() is not None
    d = np.full((4, 6), 3.0, np.float32)
    d[0, 0], d[1, 1] = np.nan, -5.0  # both on pixels marked invalid: allowed
    v = np.ones((4, 6), bool)
    v[0, 0] = v[1, 1] = False
    lab = _labels(d1=d, valid={"d1": v, "d2": np.ones((4, 6), bool), "flow": np.ones((4, 6), bool)})
    lab.validate()


@pytest.mark.parametrize("value,msg", [(np.nan, "1 NaN/inf values"), (np.inf, "1 NaN/inf values"),
                                       (-0.5, "negative disparities (min -0.500)")])
def test_bad_disparity_on_a_valid_pixel_is_named(value, msg):
    d = np.full((4, 6), 3.0, np.float32)
    d[2, 3] = value
    with pytest.raises(LabelError, match="teacherX: d2 has") as e:
        _labels(d2=d).validate("teacherX")
    assert msg in str(e.value)


def test_non_finite_flow_on_a_valid_pixel_is_counted_per_pixel():
    f = np.zeros((4, 6, 2), np.float32)
    f[1, 2] = np.nan  # one pixel, both channels
    f[3, 0, 1] = np.inf
    with pytest.raises(LabelError, match="flow has 2 NaN/inf values"):
        _labels(flow=f).validate()
    _labels(flow=np.full((4, 6, 2), -40.0, np.float32)).validate()  # negative flow is fine
