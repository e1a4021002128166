"""netdef stacks: exact parameter counts and a one-to-one name/shape map onto the TF variable lists."""

from __future__ import annotations

import numpy as np
import pytest

from distill.teachers.netdef import names
from distill.teachers.netdef.importer import build_stack
from tests.conftest import NETDEF_VARIABLES as VARS

COUNTS = {"netdef-dispnet-css": (116_058_783, 126), "netdef-flownet-css": (117_010_618, 126),
          "netdef-occ-fill": (38_760_621, 48)}


@pytest.mark.parametrize("teacher", sorted(COUNTS))
def test_parameter_counts(teacher):
    model = build_stack(teacher, "meta")
    params = list(model.parameters())
    assert (sum(p.numel() for p in params), len(params)) == COUNTS[teacher]


@pytest.mark.parametrize("teacher", sorted(COUNTS))
def test_names_and_shapes_map_both_directions(teacher):
    tf_vars = names.read_variables(VARS / names.NETS[teacher][1])
    assert len(tf_vars) == COUNTS[teacher][1]
    model = build_stack(teacher, "meta")
    torch_params = {n: tuple(p.shape) for n, p in model.named_parameters()}
    # torch → TF: every parameter names an existing variable of the transposed shape
    for n, shape in torch_params.items():
        assert tf_vars[names.tf_name(n)] == names.tf_shape(shape), n
    # TF → torch: every variable names an existing parameter of the transposed shape
    for v, shape in tf_vars.items():
        t = names.torch_name(v)
        assert t in torch_params, v
        assert names.tf_shape(torch_params[t]) == shape and names.tf_name(t) == v
    assert len(torch_params) == len(tf_vars)


def test_layout_conversion_roundtrip():
    k = np.arange(4 * 4 * 16 * 101, dtype=np.float32).reshape(4, 4, 16, 101)  # deconv (kh, kw, out, in)
    t = names.to_torch("net3/decoder/refine_0/deconv/kernel", k)
    assert t.shape == (101, 16, 4, 4) and t[7, 3, 1, 2] == k[1, 2, 3, 7]
    np.testing.assert_array_equal(names.to_tf("net3.decoder.refine_0.deconv.weight", t), k)
    c = np.arange(7 * 7 * 3 * 64, dtype=np.float32).reshape(7, 7, 3, 64)  # conv HWIO
    assert names.to_torch("net1/features/conv1/kernel", c)[5, 2, 6, 1] == c[6, 1, 2, 5]
    with pytest.raises(KeyError):
        names.torch_name("global_step")
