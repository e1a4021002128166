"""The picture of one sample (``distill show``): a row of input images, then one row of three per quantity (D1, D2,
Fl): the GT, the estimate and the devkit's error image, each with a colour bar in px below it, and the pair's devkit
metrics in the title.

Colours are those of ``distill.viz.colors``: disparity in the devkit's false colours, flow in the Middlebury wheel,
errors in the devkit's log colours; GT and estimate share the GT's scale, as the devkit draws them. Pixels without
GT are ``NO_GT`` grey, pixels without an estimate ``NO_ESTIMATE`` grey; the legend names both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from distill.labels.gt import OCC_FOLDERS
from distill.viz.colors import (
    LOG_COLORS,
    NO_ESTIMATE,
    NO_GT,
    disp_error_image,
    disp_to_color,
    flow_error_image,
    flow_to_color,
    painted,
)
from distill.viz.figure import new_figure
from distill.viz.sample import METRICS, QUANTITIES, Quantity, Sample

WIDTH_IN = 18.0
# the error bins' lower edges in px where the 3 px bound is the binding one (|GT| <= 60 px): 3 × LOG_COLORS' edges
ERROR_EDGES_PX = tuple(3.0 * e for e in LOG_COLORS[:, 0]) + (96.0,)
FLOW_KEY_DIRECTIONS = ((1.0, 0.0, "→"), (0.0, 1.0, "↓"), (-1.0, 0.0, "←"), (0.0, -1.0, "↑"))
_WHAT = {name: what for name, _, _, what in QUANTITIES}
_GT_FOLDER = {name: OCC_FOLDERS[comp] for name, comp, _, _ in QUANTITIES}


@dataclass
class SampleFigure:
    """The figure and its parts: ``rows`` quantity -> (GT, estimate, error) axes; ``colorbars`` maps an image axes to
    its colour bar; ``images`` holds the axes of the input images; ``title`` is the figure's title."""

    fig: object
    rows: dict[str, tuple]
    colorbars: dict
    images: tuple
    title: str


def metrics_line(metrics: dict[str, float]) -> str:
    """"D1-all 4.12 %  ·  D2-all ...": the pair's outlier rates, in the order of ``METRICS``."""
    parts = [f"{k} {metrics[k]:.2f} %" for k in METRICS if k in metrics]
    return "  ·  ".join(parts) if parts else "no devkit metrics: they need the GT and an estimate"


def _rgb(values, valid, q: Quantity, scale: float, missing: tuple[int, int, int]) -> np.ndarray:
    ok = np.ones(values.shape[:2], bool) if valid is None else np.asarray(valid, bool)
    ok = ok & np.isfinite(values).reshape(*values.shape[:2], -1).all(axis=-1)
    img = flow_to_color(values, scale, ok) if q.is_flow else disp_to_color(values, ok, scale)
    img[~ok] = missing
    return img


def _scale(q: Quantity) -> float:
    """The colour scale (px): the largest GT value (magnitude for flow), else the estimate's; at least 1."""
    for values, valid in ((q.gt, q.gt_valid), (q.est, q.est_valid)):
        if values is None:
            continue
        ok = np.ones(values.shape[:2], bool) if valid is None else np.asarray(valid, bool)
        v = np.linalg.norm(values, axis=-1) if q.is_flow else values
        v = v[ok & np.isfinite(v)]
        if v.size:
            return max(float(v.max()), 1.0)
    return 1.0


def _error_rgb(q: Quantity) -> np.ndarray:
    est_valid = np.ones(q.est.shape[:2], bool) if q.est_valid is None else np.asarray(q.est_valid, bool)
    est_valid = est_valid & np.isfinite(q.est).reshape(*q.est.shape[:2], -1).all(axis=-1)
    est = np.nan_to_num(q.est)
    fn = flow_error_image if q.is_flow else disp_error_image
    img = fn(est, q.gt, q.gt_valid, q.noc_valid, est_valid=est_valid)
    img[~painted(q.gt_valid)] = NO_GT
    return img


def _value_bar(fig, ax, q: Quantity, scale: float):
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import ListedColormap, Normalize

    ramp = np.linspace(0.0, scale, 256, dtype=np.float32)
    if q.is_flow:
        colours = flow_to_color(np.stack([ramp, np.zeros_like(ramp)], -1)[None], scale)[0]
    else:
        colours = disp_to_color(ramp[None], None, scale)[0]
    bar = fig.colorbar(ScalarMappable(Normalize(0.0, scale), ListedColormap(colours / 255.0)), ax=ax,
                       orientation="horizontal", fraction=0.2 if q.is_flow else 0.08, pad=0.03,
                       aspect=20 if q.is_flow else 40)
    if q.is_flow:  # one strip per direction: the wheel's colour at each magnitude
        strips = [flow_to_color(np.stack([ramp * du, ramp * dv], -1)[None], scale)[0] for du, dv, _ in
                  FLOW_KEY_DIRECTIONS]
        lo, hi = bar.ax.get_ylim()
        bar.ax.imshow(np.stack(strips), extent=(0.0, scale, lo, hi), aspect="auto", interpolation="nearest",
                      zorder=3)
        arrows = " ".join(a for _, _, a in FLOW_KEY_DIRECTIONS)
        bar.set_label(f"flow magnitude (px); strips top to bottom: direction {arrows}", fontsize=8)
    else:
        bar.set_label("disparity (px)", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    return bar


def _error_bar(fig, ax):
    from matplotlib.cm import ScalarMappable
    from matplotlib.colors import BoundaryNorm, ListedColormap

    edges = list(ERROR_EDGES_PX)
    sm = ScalarMappable(BoundaryNorm(edges, len(LOG_COLORS)), ListedColormap(LOG_COLORS[:, 2:] / 255.0))
    bar = fig.colorbar(sm, ax=ax, orientation="horizontal", fraction=0.08, pad=0.03, aspect=40, spacing="uniform",
                       ticks=edges[:-1])
    bar.ax.set_xticklabels([f"{e:.2g}" for e in edges[:-1]])
    bar.set_label("error (px): bin edges where |GT| ≤ 60 px (above: × |GT| / 60); from 3 on: outlier (> 3 px and "
                  "> 5 %)", fontsize=8)
    bar.ax.tick_params(labelsize=7)
    return bar


def _blank(ax, text: str) -> None:
    ax.set_axis_off()
    ax.text(0.5, 0.5, text, ha="center", va="center", fontsize=9, color="0.35", transform=ax.transAxes)


def _share(mask) -> str:
    return f"{100.0 * np.count_nonzero(mask) / mask.size:.0f} % of the pixels"


def _row(sub, q: Quantity, sample: Sample, colorbars: dict) -> tuple:
    axes = tuple(sub.subplots(1, 3))
    metric = {"D1": "D1-all", "D2": "D2-all", "Fl": "Fl-all"}[q.name]
    rate = f": {metric} {sample.metrics[metric]:.2f} %" if metric in sample.metrics else ""
    sub.suptitle(f"{q.name} ({_WHAT[q.name]}){rate}", fontsize=10, fontweight="bold")
    scale = _scale(q)
    ax_gt, ax_est, ax_err = axes
    if q.gt is not None:
        ax_gt.imshow(_rgb(q.gt, q.gt_valid, q, scale, NO_GT), interpolation="antialiased")
        ax_gt.set_title(f"GT ({_GT_FOLDER[q.name]}): {_share(q.gt_valid)}", fontsize=9)
        colorbars[ax_gt] = _value_bar(sub, ax_gt, q, scale)
    else:
        _blank(ax_gt, "no GT for this pair")
    if q.est is not None:
        ax_est.imshow(_rgb(q.est, q.est_valid, q, scale, NO_ESTIMATE), interpolation="antialiased")
        cover = f": valid at {_share(q.est_valid)}" if q.est_valid is not None and not np.all(q.est_valid) else ""
        ax_est.set_title(f"{sample.estimate}{cover}", fontsize=9)
        colorbars[ax_est] = _value_bar(sub, ax_est, q, scale)
    else:
        _blank(ax_est, f"no {sample.estimate.split(' ')[0]}")
    if q.gt is not None and q.est is not None:
        ax_err.imshow(_error_rgb(q), interpolation="antialiased")
        ax_err.set_title("error, devkit log colours (missing estimates filled as the devkit scores)", fontsize=9)
        colorbars[ax_err] = _error_bar(sub, ax_err)
    else:
        _blank(ax_err, "no error map: it needs the GT and an estimate")
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    return axes


def _legend(fig, sample: Sample) -> None:
    from matplotlib.patches import Patch

    qs = sample.quantities
    entries = []
    if any(q.gt is not None and not np.all(q.gt_valid) for q in qs):
        entries.append((NO_GT, "no GT"))
    if any(q.est is not None and q.est_valid is not None and not np.all(q.est_valid) for q in qs):
        entries.append((NO_ESTIMATE, f"no {sample.estimate}"))
    if any(q.gt is not None and q.est is not None and q.noc_valid is not None for q in qs):
        entries.append((tuple(LOG_COLORS[3, 2:] // 2), "error map at half brightness: occluded (in occ GT, not noc)"))
    if entries:
        fig.legend(handles=[Patch(facecolor=np.array(c) / 255.0, edgecolor="0.3", label=t) for c, t in entries],
                   loc="outside lower center", ncols=len(entries), fontsize=8, frameon=False)


def sample_figure(sample: Sample) -> SampleFigure:
    """The figure of ``sample`` as a matplotlib ``Figure`` (Agg canvas) and its parts."""
    h, w = next((q.gt if q.gt is not None else q.est).shape[:2] for q in sample.quantities
                if q.gt is not None or q.est is not None)
    aspect = h / w
    cell = WIDTH_IN / 3.0
    heights = [WIDTH_IN / 4.0 * aspect + 0.45] if sample.images else []
    heights += [cell * aspect + (1.3 if q.is_flow else 1.05) for q in sample.quantities]
    fig = new_figure(WIDTH_IN, sum(heights) + 0.9)
    subs = list(np.atleast_1d(fig.subfigures(len(heights), 1, height_ratios=heights)))
    title = "\n".join([sample.title, metrics_line(sample.metrics), *sample.notes])
    fig.suptitle(title, fontsize=11)
    images = ()
    if sample.images:
        top = subs.pop(0)
        names = [k for k in ("L1", "R1", "L2", "R2") if k in sample.images]
        images = tuple(np.atleast_1d(top.subplots(1, 4)))
        for ax, name in zip(images, names + [""] * (4 - len(names)), strict=True):
            ax.set_axis_off()
            if name:
                ax.imshow(sample.images[name], interpolation="antialiased")
                ax.set_title({"L1": "L1 (left, frame t)", "R1": "R1 (right, frame t)", "L2": "L2 (left, frame t+1)",
                              "R2": "R2 (right, frame t+1)"}[name], fontsize=8)
        images = images[:len(names)]
    colorbars: dict = {}
    rows = {q.name: _row(sub, q, sample, colorbars) for sub, q in zip(subs, sample.quantities, strict=True)}
    _legend(fig, sample)
    return SampleFigure(fig, rows, colorbars, images, title)
