"""The one mapping between PyTorch parameter names/layouts and the TF checkpoint variables.

Module attributes mirror the TF scopes (see blocks.py), so the name map is mechanical and one to one:

    torch  net1.upper.encoder.predict.conv.weight  (out, in, kh, kw)   Conv2d
    TF     net1/upper/encoder/predict/conv/kernel  (kh, kw, in, out)   HWIO
    torch  net3.decoder.refine_0.deconv.weight     (in, out, kh, kw)   ConvTranspose2d
    TF     net3/decoder/refine_0/deconv/kernel     (kh, kw, out, in)
    torch  <...>.bias  ↔  TF <...>/bias            (C,) copied 1:1

Both kernels convert with transpose(3, 2, 0, 1) and no spatial flip (checked against the TF graphs;
docs/teachers_netdef.md).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

# Registered teacher name → (stack key in stacks.STACKS, variable list in tests/data/netdef_variables/,
# file in a weights DIR)
NETS: dict[str, tuple[str, str, str]] = {
    "netdef-dispnet-css": ("dispnet-css", "dispnet_css.tsv", "dispnet_css.safetensors"),
    "netdef-flownet-css": ("flownet-css", "flownet_css.tsv", "flownet_css.safetensors"),
    "netdef-occ-fill": ("occ-fill", "occ_fill.tsv", "occ_fill.safetensors"),
}
_SUFFIX = {"weight": "kernel", "bias": "bias"}
_SUFFIX_INV = {v: k for k, v in _SUFFIX.items()}


def tf_name(torch_name: str) -> str:
    """``net1.features.conv1.weight`` → ``net1/features/conv1/kernel``."""
    *scope, leaf = torch_name.split(".")
    return "/".join([*scope, _SUFFIX[leaf]])


def torch_name(tf_var: str) -> str:
    """Inverse of :func:`tf_name`; KeyError for a variable that is not a kernel or bias."""
    *scope, leaf = tf_var.split("/")
    return ".".join([*scope, _SUFFIX_INV[leaf]])


def is_kernel(tf_var: str) -> bool:
    return tf_var.endswith("/kernel")


def tf_shape(torch_shape: tuple[int, ...]) -> tuple[int, ...]:
    """The TF shape of a parameter: 4-D kernels (a, b, kh, kw) → (kh, kw, b, a); biases unchanged."""
    if len(torch_shape) == 4:
        a, b, kh, kw = torch_shape
        return (kh, kw, b, a)
    return tuple(torch_shape)


def to_torch(tf_var: str, value: np.ndarray) -> np.ndarray:
    """TF layout → torch layout (HWIO → OIHW for conv; (kh, kw, out, in) → (in, out, kh, kw) for deconv)."""
    if is_kernel(tf_var):
        return np.ascontiguousarray(value.transpose(3, 2, 0, 1))
    return np.ascontiguousarray(value)


def to_tf(torch_param: str, value: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_torch` (the transpose (3, 2, 0, 1) applied backwards is (2, 3, 1, 0))."""
    if torch_param.endswith(".weight") and value.ndim == 4:
        return np.ascontiguousarray(value.transpose(2, 3, 1, 0))
    return np.ascontiguousarray(value)


def read_variables(path: str | Path) -> dict[str, tuple[int, ...]]:
    """Parse a ``tf_name<TAB>tf_shape`` list (header line and ``#`` comments skipped) → name → shape."""
    out: dict[str, tuple[int, ...]] = {}
    for line in Path(path).read_text().splitlines():
        if not line.strip() or line.startswith("#") or line.startswith("tf_name"):
            continue
        name, shape = line.split("\t")
        out[name] = tuple(int(s) for s in shape.split(",") if s)
    return out


def expected_variables(model) -> dict[str, tuple[int, ...]]:
    """TF name → TF shape for every parameter of a stack module (what a checkpoint must hold)."""
    return {tf_name(n): tf_shape(tuple(p.shape)) for n, p in model.named_parameters()}
