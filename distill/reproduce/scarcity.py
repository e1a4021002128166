"""`distill reproduce gt-scarcity`: how much GT a run needs before the proxies stop helping.

For each count N of GT sequences (nested subsets of the training sequences: the first N of one seeded
permutation, so the 8 are among the 32), two rows at equal steps, from the same initial student:

    Gt      the GT pairs (10→11) of those N sequences alone
    Px→Gt   proxies of every multiview pair of *all* training sequences (proxies are free), then the same N GT pairs

each over the preset's seeds, scored on the held-out sequences as Table 2's cells are (distill.reproduce.cells).
OUT/scarcity/<row>/gt<N>/seed<k>/ holds the cells (resumable like Table 2's); OUT/scarcity.json every number
and OUT/scarcity.png held-out F1-all and D1-all against N.
"""

from __future__ import annotations

import json
import statistics
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

from distill.labels.atomic import write_text_atomic
from distill.labels.errors import ConfigError
from distill.reproduce.cells import ROWS, cell_precisions, run_cell
from distill.reproduce.chart import row_colour
from distill.reproduce.lock import run_when_free
from distill.reproduce.presets import resolve_preset

SCARCITY_ROWS = tuple(r for r in ROWS if r.key in ("gt", "px-then-gt"))
METRICS = ("F1-All", "D1-All")


def gt_subsets(train: tuple[int, ...], counts: tuple[int, ...], seed: int = 0) -> dict[int, tuple[int, ...]]:
    """Nested GT subsets: the first N of one seeded permutation of ``train``, sorted, for each N of ``counts``."""
    bad = [n for n in counts if not 1 <= n <= len(train)]
    if bad:
        raise ConfigError(f"--gt-counts {bad}: each count must be in 1..{len(train)} (the training sequences)")
    order = np.random.default_rng([seed, 0x6C7]).permutation(np.asarray(train))
    return {n: tuple(sorted(int(s) for s in order[:n])) for n in counts}


def summarise(cells: list[dict]) -> list[dict]:
    """Per (row, N): mean, min, max and per-seed values of each metric."""
    out = []
    for row in SCARCITY_ROWS:
        for n in sorted({c["gt_count"] for c in cells}):
            mine = sorted((c for c in cells if c["row"] == row.key and c["gt_count"] == n), key=lambda c: c["seed"])
            if not mine:
                continue
            stats = {}
            for m in METRICS + ("D2-All", "SF-All"):
                vals = [c["scores"][m] for c in mine]
                stats[m] = {"mean": statistics.fmean(vals), "min": min(vals), "max": max(vals), "seeds": vals}
            out.append({"row": row.key, "label": row.label, "gt_count": n, "stats": stats,
                        "converged": [c.get("convergence", {}).get("converged") for c in mine]})
    return out


def render(points: list[dict], title: str):
    """Held-out F1-All and D1-All (%) against the number of GT sequences (log x) as a matplotlib Figure: one line
    per row, the mean over seeds with a min–max band."""
    from distill.viz.scarcity_chart import scarcity_figure

    series = [{"label": row.label, "colour": row_colour(row.key), "points": [p for p in points if p["row"] == row.key]}
              for row in SCARCITY_ROWS]
    return scarcity_figure([s for s in series if s["points"]], METRICS, title)


def scarcity_title(preset: str, variant: str, seeds: int, heldout: int) -> str:
    """The words heading the plot."""
    return (f"GT scarcity, preset {preset}: {variant} student, {seeds} seed(s), {heldout} held-out pairs, "
            "equal steps")


def write_scarcity(path: Path, points: list[dict], title: str) -> Path:
    """:func:`render` as a PNG at ``path`` (atomically), ``title`` also its description."""
    from distill.viz.figure import save_png

    return save_png(render(points, title), path, description=title)


SCARCITY_RECIPE = "scarcity_recipe.toml"  # the sweep's resolved recipe in OUT, beside its scarcity.json


def reproduce_gt_scarcity(req, counts: tuple[int, ...] | None = None, log=None, on_progress=None) -> dict:
    """Run (or resume) the sweep for ``req`` (a run.Table2Request); returns what OUT/scarcity.json holds."""
    from distill.reproduce.run import _machine, prepare, write_recipe

    log = log or (lambda s: print(s, file=sys.stderr))
    preset = resolve_preset(req.preset)
    out = Path(req.out)
    t_start = time.perf_counter()
    prep = prepare(req, preset, log)
    write_recipe(out / SCARCITY_RECIPE, preset)
    ctx = prep.ctx
    counts = tuple(counts or preset.scarcity_counts)
    subsets = gt_subsets(ctx.train_sequences, counts)
    seeds = req.seeds or preset.scarcity_seeds
    tasks, counted = [], []
    for n in counts:
        for row in SCARCITY_ROWS:
            for seed in range(seeds):
                if subsets[n] == tuple(sorted(ctx.train_sequences)):  # all of them: Table 2's own cell
                    tasks.append(partial(run_cell, ctx, row, seed, log))
                else:
                    tasks.append(partial(run_cell, ctx, row, seed, log, gt_sequences=subsets[n],
                                         cell=out / "scarcity" / row.key / f"gt{n}" / f"seed{seed}"))
                counted.append(n)
    done = run_when_free(tasks, log, on_done=on_progress)
    cells = [{**cell, "gt_count": n} for cell, n in zip(done, counted, strict=True)]
    points = summarise(cells)
    title = scarcity_title(preset.name, preset.variant, seeds, len(ctx.heldout))
    results = {"preset": preset.name, "variant": preset.variant, "counts": list(counts), "seeds": list(range(seeds)),
               "gt_subsets": {str(n): list(s) for n, s in subsets.items()}, "heldout": list(ctx.heldout),
               "teacher": prep.teacher, "points": points, "cells": cells, "provenance": prep.provenance,
               "all_converged": all(v is True for p in points for v in p["converged"]),
               "seconds": {"total_this_invocation": time.perf_counter() - t_start},
               "cells_skipped": sum(1 for c in cells if c["skipped"]), "machine": _machine(),
               "precisions": cell_precisions(cells)}
    write_text_atomic(out / "scarcity.json", json.dumps(results, indent=1, ensure_ascii=False))
    write_scarcity(out / "scarcity.png", points, title)
    return results
