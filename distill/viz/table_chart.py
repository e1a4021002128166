"""Grouped bar chart of a results table (Table 2): one group per metric, one bar per row.

The left panel holds our rows: the mean over seeds, with an error bar from the lowest to the highest seed. The
paper's numbers, when given, go in a separate panel on its own y axis: they were measured on real KITTI 2015,
ours on a synthetic stand-in, and are not comparable.
"""

from __future__ import annotations

from distill.viz.figure import colour, new_figure

OURS_TITLE = "This reproduction\non the synthetic KITTI stand-in"
PAPER_TITLE = "The paper\non real KITTI 2015: not comparable with the left"
Y_LABEL = "held-out outliers (%)"
PAPER_Y_LABEL = "outliers on 40 KITTI training images (%)"


def table_figure(rows: list[dict], columns: tuple[str, ...], title: str, paper: dict | None = None,
                 paper_title: str = PAPER_TITLE):
    """The chart as a matplotlib ``Figure``.

    ``rows``: [{"label", "colour": palette index, "stats": {column: {"mean", "min", "max"}}}] in %, a column
    missing from a row's stats leaving its bar out; ``paper``: {row label: {column: %}}, drawn in the second
    panel in the colours of the rows of the same label.
    """
    paper = {k: v for k, v in (paper or {}).items() if v}
    fig = new_figure(11.0 if paper else 8.0, 4.8)
    if paper:
        ours, theirs = fig.subplots(1, 2, width_ratios=(1.5, 1.0))
    else:
        ours, theirs = fig.subplots(1, 1), None
    fig.suptitle(title, fontsize=11)
    n_seeds = max((len(s.get("seeds", ())) for r in rows for s in r["stats"].values()), default=0)
    _bars(ours, rows, columns, lambda r, c: _mean_and_range(r["stats"].get(c)), Y_LABEL)
    ours.set_title(OURS_TITLE, fontsize=10)
    ours.legend(title=f"mean over {n_seeds} seeds; error bars: min–max" if n_seeds else
                "mean over seeds; error bars: min–max", fontsize=8, title_fontsize=8, loc="upper center",
                ncols=3)
    if theirs is not None:
        by_label = {r["label"]: r for r in rows}
        shown = [{"label": k, "colour": by_label[k]["colour"] if k in by_label else i, "paper": v}
                 for i, (k, v) in enumerate(paper.items())]
        _bars(theirs, shown, columns, lambda r, c: (r["paper"][c], None) if c in r["paper"] else None,
              PAPER_Y_LABEL)
        theirs.set_title(paper_title, fontsize=10)
        theirs.legend(title="as published", fontsize=8, title_fontsize=8, loc="upper center", ncols=2)
    return fig


def _mean_and_range(s: dict | None):
    """(mean, (mean − min, max − mean)) of one cell's stats, None when the row has no such column."""
    return None if s is None else (s["mean"], (s["mean"] - s["min"], s["max"] - s["mean"]))


def _bars(ax, rows: list[dict], columns: tuple[str, ...], value, ylabel: str) -> None:
    """One bar per row in each column's group; ``value(row, column)`` → (height, (below, above) | None) or None."""
    width = 0.8 / max(1, len(rows))
    top = 0.0
    for ri, r in enumerate(rows):
        xs, hs, errs = [], [], []
        for ci, c in enumerate(columns):
            v = value(r, c)
            if v is None:
                continue
            xs.append(ci - 0.4 + width * (ri + 0.5))
            hs.append(v[0])
            errs.append(v[1] or (0.0, 0.0))
            top = max(top, v[0] + errs[-1][1])
        has_err = any(e != (0.0, 0.0) for e in errs)
        ax.bar(xs, hs, width * 0.92, color=colour(r["colour"]), label=r["label"],
               yerr=[[e[0] for e in errs], [e[1] for e in errs]] if has_err else None,
               error_kw={"elinewidth": 1.0, "capsize": 2.5, "ecolor": "black"})
    ax.set_xticks(range(len(columns)), [c for c in columns])
    ax.set_xlim(-0.5, len(columns) - 0.5)
    ax.set_ylim(0, top * 1.4 if top > 0 else 1.0)  # room above the bars for the legend
    ax.set_xlabel("metric (devkit outlier rate)")
    ax.set_ylabel(ylabel)
    ax.grid(axis="y", color="0.9")
    ax.set_axisbelow(True)
