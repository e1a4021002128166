"""Grouped bar chart of Table 2 drawn with cv2 (no matplotlib in the environment): one group per column,
one filled bar per row (our mean, with a min–max whisker over seeds) and an outlined bar for the paper."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from distill.reproduce.table import COLS
from manifests.atomic import atomic_path

# BGR colours, one per row
COLOURS = ((180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148), (75, 86, 140))


def render(rows: list[dict], title: str, size: tuple[int, int] = (1100, 520)) -> np.ndarray:
    """H×W×3 uint8 BGR image of the chart."""
    import cv2

    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    left, right, top, bottom = 60, 20, 50, 110
    vals = [r["stats"][c]["max"] for r in rows for c in COLS if c in r["stats"]]
    vals += [r["paper"][c] for r in rows if r["paper"] for c in COLS]
    vmax = max(vals + [1.0]) * 1.1
    y_of = lambda v: int(h - bottom - (h - top - bottom) * v / vmax)  # noqa: E731
    font = cv2.FONT_HERSHEY_SIMPLEX
    cv2.putText(img, title, (left, 30), font, 0.6, (0, 0, 0), 1, cv2.LINE_AA)
    step = 10 ** int(np.floor(np.log10(vmax / 2)))
    for t in np.arange(0, vmax, step * (2 if vmax / step > 10 else 1)):
        y = y_of(t)
        cv2.line(img, (left, y), (w - right, y), (225, 225, 225), 1)
        cv2.putText(img, f"{t:g}", (8, y + 4), font, 0.4, (90, 90, 90), 1, cv2.LINE_AA)
    group_w = (w - left - right) / len(COLS)
    bar = group_w * 0.8 / max(1, 2 * len(rows))
    for gi, col in enumerate(COLS):
        x0 = left + gi * group_w + group_w * 0.1
        for ri, r in enumerate(rows):
            colour = COLOURS[ri % len(COLOURS)]
            xa = int(x0 + 2 * ri * bar)
            if col in r["stats"]:
                s = r["stats"][col]
                cv2.rectangle(img, (xa, y_of(s["mean"])), (int(xa + bar) - 1, y_of(0)), colour, -1)
                xm = int(xa + bar / 2)
                cv2.line(img, (xm, y_of(s["min"])), (xm, y_of(s["max"])), (0, 0, 0), 1)
            if r["paper"]:
                xb = int(xa + bar)
                cv2.rectangle(img, (xb, y_of(r["paper"][col])), (int(xb + bar) - 1, y_of(0)), colour, 1)
        cv2.putText(img, f"{col} (%)", (int(x0 + group_w * 0.25), h - bottom + 20), font, 0.5, (0, 0, 0), 1,
                    cv2.LINE_AA)
    for ri, r in enumerate(rows):  # legend
        x, y = left + (ri % 3) * 330, h - bottom + 50 + (ri // 3) * 22
        cv2.rectangle(img, (x, y - 10), (x + 14, y + 2), COLOURS[ri % len(COLOURS)], -1)
        cv2.putText(img, r["label"].replace("→", "->"), (x + 20, y), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, "filled: ours (mean, whisker min-max over seeds)   outlined: paper", (left, h - 8), font, 0.42,
                (60, 60, 60), 1, cv2.LINE_AA)
    return img


def write_chart(path: Path, rows: list[dict], title: str) -> Path:
    import cv2

    path = Path(path)
    with atomic_path(path) as tmp:
        if not cv2.imwrite(str(tmp), render(rows, title)):
            raise OSError(f"{path}: cv2 could not write the chart")
    return path
