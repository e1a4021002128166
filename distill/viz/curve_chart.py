"""Learning curves: held-out outlier rates (%) against the training step, one panel per metric, log y axis.

One colour per series (a schedule, i.e. a row of a table): the mean over its runs (seeds) as a line and, with
more than one run, a band from the lowest to the highest run. The convergence windows (the last fifth of each
stage's steps, which distill.training.curves judges) are shaded grey, numbered, and named in the legend.
"""

from __future__ import annotations

import math

from distill.viz.figure import colour, metric_title, new_figure, set_log_y

WINDOW_GREY = "0.55"


def seed_stats(runs: list[list[dict]], metric: str) -> tuple[list[float], list[float], list[float], list[float]]:
    """(steps, mean, min, max) of ``metric`` over ``runs`` (each a list of val.jsonl records) at the global steps
    every run validated at; values in %."""
    per = [{int(r["global_step"]): float(r[metric]) for r in run if metric in r} for run in runs]
    per = [p for p in per if p]
    if not per:
        return [], [], [], []
    steps = sorted(set.intersection(*(set(p) for p in per)))
    vals = [[p[s] for p in per] for s in steps]
    return ([float(s) for s in steps], [math.fsum(v) / len(v) for v in vals], [min(v) for v in vals],
            [max(v) for v in vals])


def curves_figure(series: list[dict], metrics: tuple[str, ...], title: str,
                  windows: list[tuple[float, float, str]] = ()):
    """The figure as a matplotlib ``Figure``, two panels a row.

    ``series``: [{"label", "colour": palette index, "runs": [[val.jsonl records], ...]}]; ``windows``:
    [(first step, last step, label)] shaded and numbered in every panel, listed in the legend.
    """
    cols = 2 if len(metrics) > 1 else 1
    nrows = math.ceil(len(metrics) / cols)
    fig = new_figure(11.0 if cols == 2 else 6.5, 3.3 * nrows + 1.3)
    axes = fig.subplots(nrows, cols, squeeze=False).ravel()
    fig.suptitle(title, fontsize=11)
    runs = max((len(s["runs"]) for s in series), default=0)
    handles = []
    for mi, metric in enumerate(metrics):
        ax, shown = axes[mi], []
        for s in series:
            steps, mean, lo, hi = seed_stats(s["runs"], metric)
            if not steps:
                continue
            c = colour(s["colour"])
            line, = ax.plot(steps, mean, color=c, lw=1.6, label=s["label"])
            band = ax.fill_between(steps, lo, hi, color=c, alpha=0.2, lw=0) if len(s["runs"]) > 1 else None
            if mi == 0:
                handles.append(((band, line) if band is not None else line, s["label"]))
            shown += lo + hi
        for wi, (a, b, _) in enumerate(windows):
            ax.axvspan(a, b, color=WINDOW_GREY, alpha=0.13, lw=0)
            for x in (a, b):
                ax.axvline(x, color=WINDOW_GREY, lw=0.7, ls="--")
            ax.text((a + b) / 2, 0.985, str(wi + 1), transform=ax.get_xaxis_transform(), va="top", ha="center",
                    fontsize=8, color="0.25")
        set_log_y(ax, shown)
        ax.set_title(metric_title(metric), fontsize=10)
        ax.set_xlabel("training step")
        ax.set_ylabel(f"held-out {metric} (%, log scale)")
        ax.grid(color="0.9", which="major")
        ax.set_axisbelow(True)
        ax.set_xlim(left=0)
    for ax in axes[len(metrics):]:
        ax.set_visible(False)
    legend_title = (f"line: mean over {runs} seeds; band: min–max over seeds" if runs > 1 else
                    "held-out validation of the run")
    fig.legend([h for h, _ in handles], [t for _, t in handles], loc="outside lower left",
               ncols=min(len(handles), 3), fontsize=8, title=legend_title, title_fontsize=8)
    if windows:
        from matplotlib.patches import Patch

        fig.legend([Patch(color=WINDOW_GREY, alpha=0.25) for _ in windows],
                   [f"{i + 1}: steps {a:g}–{b:g}, {label}" for i, (a, b, label) in enumerate(windows)],
                   loc="outside lower right", fontsize=8, title="convergence windows: the last fifth of a stage",
                   title_fontsize=8)
    return fig
