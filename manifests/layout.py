"""How one sample's Labels become stored arrays (and back): quantisation, predictor, folded and packed masks.

Pure numpy (no HDF5): ``manifests.shard`` writes each :class:`Stored` as one dataset = one chunk and keeps
every array's ``meta`` in one JSON attribute of the sample group, so a read needs one attribute lookup.

Stored arrays (shard_version 2), for labels of H×W:
    d1, d2        H×W uint16 ``round(d·256)``, predictor residuals; ``valid: "nonzero"`` when the mask is
                  exactly "stored value ≠ 0" (KITTI's own rule, true for GT and for teachers that never mark
                  a disparity < 1/512 px valid): then no mask is stored at all.
    flow          H×W×2 uint16 ``round(f·64) + 2^15`` (u, v interleaved as in the labels: planar was measured
                  0.5 % smaller but needs a strided transpose on every read), predictor residuals.
    valid_<c>     only when not folded: H×ceil(W/8) uint8 ``np.packbits`` (``bits`` = W).
    conf_<c>, extra_*   uint8 ``round(p·255)`` / uint8 / packed bool / float32, as ``manifests.codec.quant_for``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from manifests.codec import Filters, Quant, dequantize, predict, quant_for, quantize, unpredict
from manifests.labels import COMPONENTS, Labels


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


def decode_arrays(metas: dict[str, dict], names: Iterable[str], read: Callable[[str], np.ndarray]) -> Labels:
    """Stored arrays ``names`` (fetched with ``read(name)``) -> Labels at label precision."""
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
