"""Full-size netdef checkpoints under the real names (random weights, written by our bundle writer) import
through `distill teachers import`, and the imported PyTorch layers match a float64 im2col on the TF kernels."""

from __future__ import annotations

import gc

import numpy as np
import pytest
import torch

from distill.teachers.netdef.importer import expected, load_weights
from distill.teachers.tfbundle import write_bundle
from tests.conftest import FULL

torch.set_num_threads(1)


def _checkpoint(teacher: str, prefix, seed: int = 0) -> dict[str, np.ndarray]:
    """Random TF-layout weights for every variable, plus trainer extras (global_step, Adam slots)."""
    rng = np.random.default_rng(seed)
    tensors = {n: (rng.standard_normal(s, dtype=np.float32) * 0.05) for n, s in expected(teacher).items()}
    first = next(iter(tensors))
    tensors["global_step"] = np.array(200000, dtype=np.int64)
    tensors[first + "/Adam"] = np.zeros_like(tensors[first])
    write_bundle(prefix, tensors)
    return tensors


def _conv_f64(x: np.ndarray, kernel_hwio: np.ndarray, bias: np.ndarray, stride: int) -> np.ndarray:
    """Explicit im2col in float64: symmetric zero pad k//2, VALID conv, bias, LeakyReLU(0.1). x C×H×W."""
    kh, kw, cin, cout = kernel_hwio.shape
    p = kh // 2
    xp = np.pad(x.astype(np.float64), ((0, 0), (p, p), (p, p)))
    oh, ow = (xp.shape[1] - kh) // stride + 1, (xp.shape[2] - kw) // stride + 1
    cols = np.empty((oh * ow, kh * kw * cin))
    for i in range(oh):
        for j in range(ow):
            patch = xp[:, i * stride : i * stride + kh, j * stride : j * stride + kw]  # C×kh×kw
            cols[i * ow + j] = patch.transpose(1, 2, 0).reshape(-1)  # (kh, kw, C) order = HWIO rows
    y = cols @ kernel_hwio.astype(np.float64).reshape(-1, cout) + bias
    y = np.where(y > 0, y, 0.1 * y)
    return y.T.reshape(cout, oh, ow)


def _check_import(cli, tmp_path, teacher: str, first: str, scope_module: str, cin: int) -> None:
    prefix = tmp_path / "snapshot-200000"
    tf = _checkpoint(teacher, prefix)
    out = tmp_path / f"{teacher}.safetensors"
    res = cli("teachers", "import", teacher, str(prefix), "--out", str(out))
    assert res.code == 0, res.stderr
    assert "ignored extra variable: global_step" in res.stderr and "/Adam" in res.stderr
    assert f"{sum(v.size for k, v in tf.items() if k in expected(teacher)):,} parameters" in res.stdout
    from distill.teachers.netdef.importer import build_stack

    model = build_stack(teacher)
    load_weights(model, out, teacher)
    enc = model.get_submodule(scope_module)
    x = np.random.default_rng(1).standard_normal((cin, 64, 128)).astype(np.float32)
    k1, b1 = tf[f"{first}/conv1/kernel"], tf[f"{first}/conv1/bias"]
    k2, b2 = tf[f"{first}/conv2/kernel"], tf[f"{first}/conv2/bias"]
    ref1 = _conv_f64(x, k1, b1, 2)
    ref2 = _conv_f64(ref1, k2, b2, 2)
    with torch.no_grad():
        y1 = enc.conv1(torch.from_numpy(x)[None])
        y2 = enc.conv2(y1)
    np.testing.assert_allclose(y1[0].numpy(), ref1, rtol=1e-4, atol=1e-4)
    np.testing.assert_allclose(y2[0].numpy(), ref2, rtol=1e-4, atol=1e-4)
    if teacher != "netdef-occ-fill":  # a transposed conv too: the (kh, kw, out, in) → (in, out, kh, kw) map
        w = model.get_submodule("net3.decoder.refine_0.deconv").weight.detach().numpy()
        np.testing.assert_array_equal(w, tf["net3/decoder/refine_0/deconv/kernel"].transpose(3, 2, 0, 1))
    del model, tf
    gc.collect()


def test_occ_fill_full_size_import(cli, tmp_path):
    _check_import(cli, tmp_path, "netdef-occ-fill", "refine_disp/encoder", "refine_disp.encoder", 5)


@pytest.mark.slow
@pytest.mark.skipif(not FULL, reason="DISTILL_FULL=1 runs the 117M-parameter imports")
@pytest.mark.parametrize("teacher,first,module,cin", [
    ("netdef-dispnet-css", "net1/features", "net1.features", 3),
    ("netdef-flownet-css", "net2/encoder", "net2.encoder", 13),
])
def test_css_full_size_import(cli, tmp_path, teacher, first, module, cin):
    _check_import(cli, tmp_path, teacher, first, module, cin)


def test_import_refuses_missing_and_misshaped(cli, tmp_path):
    want = expected("netdef-occ-fill")
    small = {n: np.zeros(s, np.float32) for n, s in want.items() if "conv6" not in n and "refine_5" not in n}
    write_bundle(tmp_path / "a", small)
    res = cli("teachers", "import", "netdef-occ-fill", str(tmp_path / "a"), "--out", str(tmp_path / "a.st"))
    assert res.code == 1 and "variables missing" in res.stderr and "refine_disp/encoder/conv6/kernel" in res.stderr
    assert not (tmp_path / "a.st").exists()
    bad = {n: np.zeros(s, np.float32) for n, s in want.items()}
    bad["refine_disp/encoder/conv1/kernel"] = np.zeros((7, 7, 6, 64), np.float32)
    write_bundle(tmp_path / "b", bad)
    res = cli("teachers", "import", "netdef-occ-fill", str(tmp_path / "b"), "--out", str(tmp_path / "b.st"))
    assert res.code == 1 and "refine_disp/encoder/conv1/kernel is float32[7, 7, 6, 64], expected float32[7, 7, 5, 64]" \
        in res.stderr
    res = cli("teachers", "import", "opencv", str(tmp_path / "b"), "--out", str(tmp_path / "c.st"))
    assert res.code == 2
    res = cli("teachers", "import", "netdef-occ-fill", str(tmp_path / "nope"), "--out", str(tmp_path / "c.st"))
    assert res.code == 1 and "nope.index" in res.stderr
