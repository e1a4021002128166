"""The seeded state-dict rule of the RAFT reference fixture (tests/data/raft/README.md): the same rule produced the
state dict that princeton-vl/RAFT's own code ran on, and rebuilds it here in the released file layout."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[1] / "data" / "raft"
STEREO_DATA = DATA.parent / "raft_stereo"  # the RAFT-Stereo fixture (tests/data/raft_stereo/README.md)
SEED = 20200
ITERS = 4
STEREO_ITERS = {"raft-stereo": 4, "raft-stereo-realtime": 7}


def key_shapes(name: str) -> list[tuple[str, tuple[int, ...], str]]:
    """(key, shape, dtype) of every tensor of princeton-vl's ``name`` state dict (``module.`` keys), file order."""
    rows = []
    data = STEREO_DATA if name.startswith("raft-stereo") else DATA
    for line in (data / f"{name}_keys.tsv").read_text().splitlines()[1:]:
        key, shape, dtype = line.split("\t")
        rows.append((key, tuple(int(s) for s in shape.split("x")) if shape else (), dtype))
    return rows


def seeded_state(rows: list[tuple[str, tuple[int, ...], str]], seed: int = SEED) -> dict:
    """Key i of the sorted keys gets values from ``torch.Generator().manual_seed(seed + i)``'s standard normals n:
    conv weights n/√fan_in, 1-D weights (BatchNorm) 1 + 0.1n, biases 0.1n, running_mean 0.1n, running_var
    1 + 0.5|n|, num_batches_tracked 0. A shortcut-norm duplicate (``layerL.0.norm3``/``norm4``) then takes the value
    of its ``layerL.0.downsample.1`` twin, as in a saved model where both names hold one tensor."""
    import torch

    out = {}
    shapes = {k: s for k, s, _ in rows}
    for i, key in enumerate(sorted(shapes)):
        shape = shapes[key]
        if key.endswith("num_batches_tracked"):
            out[key] = torch.tensor(0, dtype=torch.int64)
            continue
        n = torch.randn(shape, generator=torch.Generator().manual_seed(seed + i))
        if key.endswith("running_mean"):
            v = 0.1 * n
        elif key.endswith("running_var"):
            v = 1 + 0.5 * n.abs()
        elif key.endswith(".weight") and len(shape) == 1:
            v = 1 + 0.1 * n
        elif key.endswith(".weight"):
            v = n / math.sqrt(math.prod(shape[1:]))
        else:
            v = 0.1 * n
        out[key] = v
    for key in list(out):
        m = re.match(r"(.*\.layer\d\.0\.)norm[34](\..*)$", key)
        if m and f"{m[1]}downsample.1{m[2]}" in out:
            out[key] = out[f"{m[1]}downsample.1{m[2]}"].clone()
    return {k: out[k] for k, _, _ in rows}  # in the file's order


def stereo_pair() -> np.ndarray:
    """2×60×130×3 uint8: the left and right views of the RAFT-Stereo fixture."""
    return np.load(STEREO_DATA / "pair.npy")


def make_stereo_pair(h: int = 60, w: int = 130, d: int = 3, seed: int = 11) -> np.ndarray:
    """A random texture and the same texture 3 px further left, plus noise: right(x) = left(x + 3), disparity 3
    (how pair.npy was made)."""
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 256, (h, w + 8, 3)).astype(np.int16)
    noise = rng.integers(-8, 9, (h, w, 3))
    left, right = base[:, :w], base[:, d : d + w] + noise
    return np.clip(np.stack([left, right]), 0, 255).astype(np.uint8)


def inputs() -> np.ndarray:
    """2×H×W×3 uint8: the two frames of the fixture."""
    return np.load(DATA / "frames.npy")


def make_frames(h: int = 121, w: int = 121, seed: int = 7) -> np.ndarray:
    """A random texture and the same texture shifted 3 px right and 2 px down, plus noise (how frames.npy was made)."""
    rng = np.random.default_rng(seed)
    base = rng.integers(0, 256, (h + 8, w + 8, 3)).astype(np.int16)
    noise = rng.integers(-8, 9, (h, w, 3))
    f1, f2 = base[4 : 4 + h, 4 : 4 + w], base[2 : 2 + h, 1 : 1 + w] + noise
    return np.clip(np.stack([f1, f2]), 0, 255).astype(np.uint8)
