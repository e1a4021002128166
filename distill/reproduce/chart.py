"""Grouped bar chart of Table 2 drawn with cv2 (no matplotlib in the environment): one group per column,
one filled bar per row (our mean, with a min–max whisker over seeds) and an outlined bar for the paper."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from distill.labels.atomic import atomic_path
from distill.reproduce.table import COLS

# BGR colours, one per row
COLOURS = ((180, 119, 31), (14, 127, 255), (44, 160, 44), (40, 39, 214), (189, 103, 148), (75, 86, 140))


def ticks(vmax: float) -> np.ndarray:
    """Round grid values in [0, vmax): steps of 1, 2, 10, 20 … × a power of ten, at most about ten of them."""
    step = 10.0 ** np.floor(np.log10(vmax / 2))
    step *= 2 if vmax / step > 10 else 1
    return np.round(np.arange(0, vmax, step), 10)


def put_title(img: np.ndarray, text: str, at: tuple[int, int], scale: float) -> None:
    """``text`` at ``at``, its font shrunk until it fits the image's width (a long teacher name would be cut)."""
    import cv2

    font, room = cv2.FONT_HERSHEY_SIMPLEX, img.shape[1] - at[0] - 10
    width = max(1, cv2.getTextSize(text, font, scale, 1)[0][0])
    fit = scale * min(1.0, room / width)
    # the width is not proportional to the scale (the glyphs snap to whole pixels): measure again until it fits
    while fit > 0.05 and cv2.getTextSize(text, font, fit, 1)[0][0] > room:
        fit *= 0.97
    cv2.putText(img, text, at, font, fit, (0, 0, 0), 1, cv2.LINE_AA)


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
    put_title(img, title, (left, 30), 0.6)
    for t in ticks(vmax):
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
    return write_png(path, render(rows, title))


CURVE_METRICS = ("D1-all", "D2-all", "Fl-all", "SF-all")


def render_curves(series: list[dict], title: str, size: tuple[int, int] = (1100, 640)) -> np.ndarray:
    """H×W×3 uint8 BGR image: one panel per metric of ``CURVE_METRICS`` (held-out %, against the global step),
    one line per entry of ``series`` ({"label", "colour": row index, "points": val.jsonl records}); the
    legend lists each label once."""
    import cv2

    w, h = size
    img = np.full((h, w, 3), 255, np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    put_title(img, title, (20, 24), 0.55)
    top, legend_h = 40, 40
    pw, ph = (w - 40) // 2, (h - top - legend_h) // 2
    steps = [p["global_step"] for s in series for p in s["points"]] or [1]
    smax = max(max(steps), 1)
    for mi, metric in enumerate(CURVE_METRICS):
        ox, oy = 20 + (mi % 2) * pw, top + (mi // 2) * ph
        _curve_panel(img, (ox, oy, pw, ph), metric, series, smax)
    seen: list[tuple[str, int]] = []
    for s in series:
        if (s["label"], s["colour"]) not in seen:
            seen.append((s["label"], s["colour"]))
    for i, (label, colour) in enumerate(seen):
        x, y = 25 + i * 180, h - 15
        cv2.rectangle(img, (x, y - 10), (x + 14, y + 2), COLOURS[colour % len(COLOURS)], -1)
        cv2.putText(img, label.replace("→", "->"), (x + 20, y), font, 0.42, (0, 0, 0), 1, cv2.LINE_AA)
    return img


def _curve_panel(img: np.ndarray, box: tuple[int, int, int, int], metric: str, series: list[dict], smax: int) -> None:
    """One metric's panel of :func:`render_curves` inside ``box`` = (x, y, w, h)."""
    import cv2

    font = cv2.FONT_HERSHEY_SIMPLEX
    ox, oy, pw, ph = box
    left, right, up, down = ox + 45, ox + pw - 15, oy + 22, oy + ph - 28
    vals = [p[metric] for s in series for p in s["points"] if metric in p]
    vmax = max(vals + [1.0]) * 1.05

    def xy(step: float, v: float) -> tuple[int, int]:
        return int(left + (right - left) * step / smax), int(down - (down - up) * v / vmax)

    cv2.putText(img, f"held-out {metric} (%)", (left, oy + 14), font, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    for t in ticks(vmax):
        y = xy(0, t)[1]
        cv2.line(img, (left, y), (right, y), (230, 230, 230), 1)
        cv2.putText(img, f"{t:g}", (ox + 2, y + 4), font, 0.35, (90, 90, 90), 1, cv2.LINE_AA)
    cv2.rectangle(img, (left, up), (right, down), (160, 160, 160), 1)
    cv2.putText(img, "0", (left - 4, down + 14), font, 0.35, (90, 90, 90), 1, cv2.LINE_AA)
    cv2.putText(img, f"step {smax}", (right - 60, down + 14), font, 0.35, (90, 90, 90), 1, cv2.LINE_AA)
    for s in series:
        pts = [xy(p["global_step"], p[metric]) for p in s["points"] if metric in p]
        if len(pts) > 1:
            cv2.polylines(img, [np.array(pts, np.int32)], False, COLOURS[s["colour"] % len(COLOURS)], 1, cv2.LINE_AA)


def write_png(path: Path, image: np.ndarray) -> Path:
    """``image`` (BGR uint8) as a PNG at ``path``, atomically."""
    import cv2

    path = Path(path)
    with atomic_path(path, keep_suffix=True) as tmp:  # cv2.imwrite picks PNG by the suffix
        if not cv2.imwrite(str(tmp), image):
            raise OSError(f"{path}: cv2 could not write the image")
    return path
