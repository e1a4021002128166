"""How one sample's Labels become stored arrays (and back): quantisation, predictor, folded and packed masks.

Pure numpy (no HDF5): ``distill.labels.shard`` writes each :class:`Stored` as one dataset = one chunk and keeps
every array's ``meta`` in one JSON attribute of the sample group, so a read needs one attribute lookup.

Stored arrays (shard_version 2), for labels of H×W:
    d1, d2        H×W uint16 ``round(d·256)``, predictor residuals; ``valid: "nonzero"`` when the mask is
                  exactly "stored value ≠ 0" (KITTI's own rule, true for GT and for teachers that never mark
                  a disparity < 1/512 px valid): then no mask is stored at all.
    flow          H×W×2 uint16 ``round(f·64) + 2^15`` (u, v interleaved as in the labels: planar was measured
                  0.5 % smaller but needs a strided transpose on every read), predictor residuals.
    valid_<c>     only when not folded: H×ceil(W/8) uint8 ``np.packbits`` (``bits`` = W).
    conf_<c>, extra_*   uint8 ``round(p·255)`` / uint8 / packed bool / float32, as ``distill.labels.codec.quant_for``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from distill.labels.codec import (
    BOOL,
    F32,
    PREDICTORS,
    U8_PROB,
    U16_DISP,
    U16_FLOW,
    UINT8,
    Filters,
    Quant,
    dequantize,
    predict,
    quant_for,
    quantize,
    unpredict,
)
from distill.labels.schema import COMPONENTS, Labels


@dataclass(frozen=True)
class Stored:
    """One array as written: dataset ``name``, its data and the JSON-able meta that decodes it."""

    name: str
    data: np.ndarray
    meta: dict


def encode_labels(labels: Labels, filters: Filters) -> tuple[list[Stored], dict[str, int]]:
    """Labels -> stored arrays (values before masks) and the per-array count of clipped pixels."""
    arrays = labels.arrays()
    out: list[Stored] = []
    clipped: dict[str, int] = {}
    folded: set[str] = set()
    for name, arr in arrays.items():
        if name.startswith("valid_") and name[6:] in folded:
            continue
        q = quant_for(name, arr)
        valid = arrays.get(f"valid_{name}")
        stored, n = quantize(arr, q, valid)
        if n:
            clipped[name] = n
        meta: dict = {"q": [q.dtype, q.scale, q.offset], "dtype": str(arr.dtype) if q.lossless else "float32"}
        if name in COMPONENTS:
            if filters.pack_masks and name != "flow" and valid is not None and np.array_equal(valid, stored != 0):
                meta["valid"] = "nonzero"
                folded.add(name)
            if filters.predictor != "none":
                stored = predict(stored, filters.predictor)
                meta["pred"] = filters.predictor
        elif stored.dtype == np.bool_ and filters.pack_masks:
            meta["bits"] = stored.shape[-1]
            stored = np.packbits(stored, axis=-1)
        out.append(Stored(name, stored, meta))
    return out, clipped


def wanted(metas: Iterable[str], components: Iterable[str] | None, confidence: bool, extras: bool) -> list[str]:
    """Which stored arrays a read needs: values and masks of ``components`` (None = all), then the rest."""
    comps = set(COMPONENTS if components is None else components)
    unknown = comps - set(COMPONENTS)
    if unknown:
        raise KeyError(f"unknown components {sorted(unknown)}; choose among {list(COMPONENTS)}")
    keep = []
    for name in metas:
        if name in COMPONENTS or name.startswith("valid_"):
            ok = name.removeprefix("valid_") in comps
        elif name.startswith("conf_"):
            ok = confidence and name[5:] in comps
        elif name.startswith("extra_"):
            ok = extras
        else:
            ok = False  # img_* and anything newer
        if ok:
            keep.append(name)
    return keep


_META_KEYS = frozenset({"q", "dtype", "pred", "valid", "bits", "shape", "stored"})


def _kinds(name: str) -> tuple[Quant, ...]:
    """The quantisations :func:`encode_labels` can give an array called ``name`` (ValueError: no such array)."""
    if name in ("d1", "d2"):
        return (U16_DISP,)
    if name == "flow":
        return (U16_FLOW,)
    if name.startswith("valid_") and name[6:] in COMPONENTS:
        return (BOOL,)
    if (name.startswith("conf_") and name[5:] in COMPONENTS) or (name.startswith("extra_") and len(name) > 6):
        return (BOOL, UINT8, U8_PROB, F32)
    raise ValueError(f"unknown array {name[:40]!r}")


def _grid(name: str, meta: dict) -> tuple[int, int]:
    """The H×W label grid an entry's stored shape implies (packed masks: W is ``bits``)."""
    shape = meta["shape"]
    if not isinstance(shape, list) or not 2 <= len(shape) <= 3 or not all(type(x) is int and x > 0 for x in shape):
        raise ValueError(f"{name}: stored shape {shape!r:.40} is not 2 or 3 positive sizes")
    if "bits" in meta:
        bits = meta["bits"]
        if type(bits) is not int or len(shape) != 2 or not 8 * shape[1] - 7 <= bits <= 8 * shape[1]:
            raise ValueError(f"{name}: {bits!r:.20} bits do not fit {shape[1]} packed bytes")
        return shape[0], bits
    if name == "flow" and (len(shape) != 3 or shape[2] != 2):
        raise ValueError(f"flow: stored shape {shape} is not H×W×2")
    return shape[0], shape[1]


def check_metas(metas: object, expected: dict | None = None) -> None:
    """ValueError unless ``metas`` (a sample's array table) is one :func:`encode_labels` writes.

    Known array names, each with its kind's quantisation and only the keys its encoding uses, on one H×W grid;
    with ``expected`` (the manifest row's ``quant``: {array: [dtype, scale, offset]}), exactly those arrays with
    those quantisations (a folded mask is in the row, not in the table). HDF5 keeps this table without a
    checksum, so a damaged one must be refused here rather than decode into wrong values.
    """
    if not isinstance(metas, dict) or not metas:
        raise ValueError("the array table is empty or not a mapping")
    grids, folded = set(), set()
    for name, meta in metas.items():
        if not isinstance(meta, dict) or not {"q", "shape", "stored"} <= set(meta) or not set(meta) <= _META_KEYS:
            raise ValueError(f"{name[:40]!r}: malformed array entry")
        q = tuple(meta["q"]) if isinstance(meta["q"], list) else ()
        if not any(q == (k.dtype, k.scale, k.offset) for k in _kinds(name)):
            raise ValueError(f"{name}: quantisation {meta['q']!r:.60} is not the one of its kind")
        if "pred" in meta and (name not in COMPONENTS or meta["pred"] not in PREDICTORS[1:]):
            raise ValueError(f"{name}: predictor {meta['pred']!r:.20}")
        if "valid" in meta:
            if name not in ("d1", "d2") or meta["valid"] != "nonzero":
                raise ValueError(f"{name}: validity {meta['valid']!r:.20}")
            folded.add(f"valid_{name}")
        if ("bits" in meta) != (q == (BOOL.dtype, BOOL.scale, BOOL.offset) and meta["stored"] == "uint8"):
            raise ValueError(f"{name}: packed-mask entry does not match its storage")
        grids.add(_grid(name, meta))
    if len(grids) != 1:
        raise ValueError(f"the arrays are not on one grid: {sorted(grids)}")
    for c in COMPONENTS:
        if c in metas and f"valid_{c}" not in metas and f"valid_{c}" not in folded:
            raise ValueError(f"{c} has no validity mask")
    if expected is not None:
        have = {n: tuple(m["q"]) for n, m in metas.items()}
        have.update({n: (BOOL.dtype, BOOL.scale, BOOL.offset) for n in folded})
        want = {n: tuple(v) for n, v in expected.items()}
        if have != want:
            diff = sorted(n for n in set(have) | set(want) if have.get(n) != want.get(n))
            raise ValueError(f"the array table differs from the manifest row's ({', '.join(diff)[:80]})")


def decode_arrays(metas: dict[str, dict], names: Iterable[str], read: Callable[[str], np.ndarray]) -> Labels:
    """Stored arrays ``names`` (fetched with ``read(name)``) -> Labels at label precision; ``metas`` has passed
    :func:`check_metas`."""
    out: dict[str, np.ndarray] = {}
    for name in names:
        meta = metas[name]
        data = read(name)
        q = Quant(*meta["q"])
        if "pred" in meta:
            data = unpredict(data, meta["pred"])
        if meta.get("valid") == "nonzero":
            out[f"valid_{name}"] = data != 0
        if "bits" in meta:
            data = np.unpackbits(data, axis=-1, count=int(meta["bits"])).view(np.bool_)
        out[name] = dequantize(data, q)
    return Labels.from_arrays(out)
