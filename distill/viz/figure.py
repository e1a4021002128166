"""Matplotlib figures for the charts: a headless figure on the Agg canvas, the row palette, metric names in words,
round log-axis ticks, and the atomic PNG writer.

Matplotlib is imported inside the functions (``import distill`` and ``distill --help`` load none of it), and a
figure is a ``matplotlib.figure.Figure`` on its own ``FigureCanvasAgg``: pyplot is never imported, so no global
backend is chosen and no figure is kept in pyplot's registry.
"""

from __future__ import annotations

import math
from pathlib import Path

from distill.labels.atomic import atomic_path

# matplotlib's tab10: row i of a table is drawn in PALETTE[i % 10] in every chart
PALETTE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f", "#bcbd22",
           "#17becf")
# the devkit's outlier rates in words (the names of distill.metrics and of RUN/val.jsonl)
METRIC_WORDS = {
    "D1-all": "disparity outliers, first frame", "D2-all": "disparity outliers, second frame",
    "Fl-all": "optical-flow outliers", "SF-all": "scene-flow outliers",
}
DPI = 100


def colour(index: int) -> str:
    """The colour of row ``index`` (hex RGB)."""
    return PALETTE[index % len(PALETTE)]


def metric_title(metric: str) -> str:
    """``metric`` in words with its name, e.g. "optical-flow outliers (Fl-all)"; the name alone when unknown."""
    words = METRIC_WORDS.get(metric) or METRIC_WORDS.get(metric.replace("F1", "Fl").replace("-All", "-all"))
    return f"{words} ({metric})" if words else metric


def new_figure(width_in: float, height_in: float):
    """An empty ``Figure`` of ``width_in`` × ``height_in`` inches (at ``DPI`` dots per inch) on the Agg canvas,
    laid out by matplotlib's constrained layout."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig




def _steps(below_2: float, below_5: float, below_10: float) -> tuple[float, ...]:
    """Mantissas from 1 to 10 (exclusive) in the given steps below 2, 5 and 10."""
    out, m = [], 1.0
    while m < 10.0 - 1e-9:
        out.append(round(m, 3))
        m += below_2 if m < 2.0 - 1e-9 else below_5 if m < 5.0 - 1e-9 else below_10
    return tuple(out)


# mantissas of log-axis ticks, coarsest first
MANTISSAS = ((1.0,), (1.0, 2.0, 5.0), (1.0, 1.2, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0), _steps(0.1, 0.2, 0.5),
             _steps(0.05, 0.1, 0.2), _steps(0.01, 0.02, 0.05))


def log_ticks(lo: float, hi: float, most: int = 7) -> list[float]:
    """Round values in [lo, hi] for a log axis: those of the coarsest set of ``MANTISSAS`` (× powers of ten) that
    gives at least three, evenly thinned to at most ``most``; [lo, hi] when no set gives two (a range narrower than
    the finest step)."""
    if not (lo > 0 and hi >= lo):
        return []
    exps = range(math.floor(math.log10(lo)) - 1, math.ceil(math.log10(hi)) + 1)
    best: list[float] = []
    for mantissas in MANTISSAS:
        found = [v for v in (round(m * 10.0 ** e, 12) for e in exps for m in mantissas)
                 if lo * (1 - 1e-9) <= v <= hi * (1 + 1e-9)]
        if len(found) > len(best):
            best = found
        if len(found) >= 3:
            break
    if len(best) < 2:
        return [lo, hi] if hi > lo else [lo]
    return best[::math.ceil(len(best) / most)]


def set_log_y(ax, values) -> None:
    """A log y axis for the positive ``values`` with round, plainly written tick labels (no minor labels)."""
    from matplotlib.ticker import FixedLocator, FuncFormatter, NullFormatter, NullLocator

    ax.set_yscale("log")
    pos = [float(v) for v in values if v > 0 and math.isfinite(v)]
    if not pos:
        return
    lo, hi = min(pos), max(pos)
    pad = (hi / lo) ** 0.06 if hi > lo else 1.1
    ax.set_ylim(lo / pad, hi * pad)
    ax.yaxis.set_major_locator(FixedLocator(log_ticks(lo / pad, hi * pad)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:.3g}"))
    ax.yaxis.set_minor_locator(NullLocator())
    ax.yaxis.set_minor_formatter(NullFormatter())


def save_png(fig, path: Path, description: str | None = None) -> Path:
    """``fig`` as a PNG at ``path``, atomically (a temporary file beside it, then os.replace); ``description``
    goes in the PNG's "Description" text chunk."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    meta = {"Software": "distill"} | ({"Description": description} if description else {})
    with atomic_path(path, keep_suffix=True) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI, metadata=meta)
    return path
