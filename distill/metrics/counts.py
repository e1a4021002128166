"""The devkit's 12 outlier counters, pooling, and its float32 arithmetic for the printed rates.

``evaluate_scene_flow.cpp`` keeps every counter as ``float`` and divides in ``float``
(``errors[i] / max(errors[i+1], 1.0f)``), so the printed ratio is a float32 quotient. Its per-metric
accumulators over images are ``float`` too: once a sum passes 2**24 (about 85 KITTI images of GT pixels)
the running sum rounds. ``devkit_rates`` replays that sequential float32 sum so that a stats file agrees
with the official binary to the last printed digit; the exact integer sums stay available in ``Counts``.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, fields

import numpy as np

# Devkit order of the counters (errors.push_back order) and of the 7 printed numbers.
COUNTER_NAMES = (
    "err_bg", "px_bg", "err_bg_est", "px_bg_est",
    "err_fg", "px_fg", "err_fg_est", "px_fg_est",
    "err_all", "px_all", "err_all_est", "px_all_est",
)  # fmt: skip
RATE_NAMES = ("bg", "bg_est", "fg", "fg_est", "all", "all_est", "density")

# Every metric the devkit writes a stats file for, in its own order of files.
METRICS = (
    "disp_noc_0", "disp_occ_0", "disp_noc_1", "disp_occ_1",
    "flow_noc", "flow_occ", "scene_flow_noc", "scene_flow_occ",
)  # fmt: skip


@dataclass(frozen=True)
class Counts:
    """Outlier and pixel counts of one metric (one image, or pooled over images by ``+``).

    ``*_est`` ("_result" in the devkit, "Est" on the leaderboard) count only pixels where the submission
    itself was valid (for scene flow: where disp_0 was valid, the devkit's quirk).
    """

    err_bg: int = 0
    px_bg: int = 0
    err_bg_est: int = 0
    px_bg_est: int = 0
    err_fg: int = 0
    px_fg: int = 0
    err_fg_est: int = 0
    px_fg_est: int = 0
    err_all: int = 0
    px_all: int = 0
    err_all_est: int = 0
    px_all_est: int = 0

    def __add__(self, other: Counts) -> Counts:
        if not isinstance(other, Counts):
            return NotImplemented
        return Counts(*(getattr(self, f.name) + getattr(other, f.name) for f in fields(self)))

    def __radd__(self, other: object) -> Counts:  # sum(list_of_counts) starts from 0
        if other == 0:
            return self
        return NotImplemented

    def as_array(self) -> np.ndarray:
        """The 12 counters in devkit order, int64."""
        return np.array([getattr(self, n) for n in COUNTER_NAMES], dtype=np.int64)

    def to_dict(self) -> dict[str, int]:
        return {n: int(getattr(self, n)) for n in COUNTER_NAMES}

    def rates(self) -> dict[str, float]:
        """bg, bg_est, fg, fg_est, all, all_est (outlier fractions) and density, as the devkit divides them."""
        return _rates_from(self.as_array().astype(np.float32))


def _rates_from(acc: np.ndarray) -> dict[str, float]:
    """7 devkit numbers from 12 float32 counters: ``err/max(px, 1)`` and ``px_all_est/max(px_all, 1)`` in float32."""
    one = np.float32(1.0)
    vals = [acc[i] / max(acc[i + 1], one) for i in range(0, 12, 2)]
    vals.append(acc[11] / max(acc[9], one))
    return {k: float(np.float32(v)) for k, v in zip(RATE_NAMES, vals, strict=True)}


def devkit_accumulate(per_image: Iterable[Counts]) -> np.ndarray:
    """The devkit's running float32 sums of the 12 counters, image by image in the given order."""
    acc = np.zeros(12, dtype=np.float32)
    for c in per_image:
        acc = (acc + c.as_array().astype(np.float32)).astype(np.float32)
    return acc


def devkit_rates(per_image: Iterable[Counts]) -> dict[str, float]:
    """The 7 numbers of a devkit stats file for images pooled in this order (float32 sums and quotients)."""
    return _rates_from(devkit_accumulate(per_image))


def format_stats_line(rates: dict[str, float]) -> str:
    """One ``stats_<metric>.txt`` as the devkit writes it: ``"%f "`` seven times, then a newline."""
    return "".join(f"{rates[k]:f} " for k in RATE_NAMES) + "\n"
