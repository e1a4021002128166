"""GT-scarcity plot: held-out outlier rates (%) against the number of GT sequences (log x), one panel per metric,
one line per row: the mean over seeds with a band from the lowest to the highest seed."""

from __future__ import annotations

from distill.viz.figure import colour, metric_title, new_figure


def scarcity_figure(series: list[dict], metrics: tuple[str, ...], title: str):
    """The plot as a matplotlib ``Figure``.

    ``series``: [{"label", "colour": palette index, "points": [{"gt_count", "stats": {metric: {"mean", "min",
    "max", "seeds"}}}]}], rates in %.
    """
    from matplotlib.ticker import FixedLocator, NullLocator

    fig = new_figure(5.0 * len(metrics) + 1.0, 4.6)
    axes = fig.subplots(1, len(metrics), squeeze=False).ravel()
    fig.suptitle(title, fontsize=11)
    counts = sorted({p["gt_count"] for s in series for p in s["points"]})
    seeds = max((len(p["stats"][m].get("seeds", ())) for s in series for p in s["points"] for m in metrics
                 if m in p["stats"]), default=0)
    for ax, metric in zip(axes, metrics, strict=True):
        for s in series:
            pts = sorted((p for p in s["points"] if metric in p["stats"]), key=lambda p: p["gt_count"])
            if not pts:
                continue
            xs = [p["gt_count"] for p in pts]
            st = [p["stats"][metric] for p in pts]
            c = colour(s["colour"])
            ax.plot(xs, [v["mean"] for v in st], color=c, lw=1.8, marker="o", ms=4, label=s["label"])
            ax.fill_between(xs, [v["min"] for v in st], [v["max"] for v in st], color=c, alpha=0.2, lw=0)
        ax.set_xscale("log")
        if counts:
            ax.xaxis.set_major_locator(FixedLocator(counts))
            ax.xaxis.set_major_formatter(lambda v, _: f"{v:g}")
            ax.xaxis.set_minor_locator(NullLocator())
            ax.set_xlim(counts[0] / 1.25, counts[-1] * 1.25)
        ax.set_title(metric_title(metric), fontsize=10)
        ax.set_xlabel("GT sequences in training (log scale)")
        ax.set_ylabel(f"held-out {metric} (%)")
        ax.grid(color="0.9")
        ax.set_axisbelow(True)
        ax.legend(title=f"line: mean over {seeds} seeds; band: min–max" if seeds > 1 else "one seed",
                  fontsize=8, title_fontsize=8)
    return fig
