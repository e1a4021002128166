"""The paper's Table 2 (cited constant), aggregation of cells into rows, and the markdown / text layout."""

from __future__ import annotations

import itertools
import math
import statistics

import numpy as np

from distill.reproduce.cells import COLUMNS, ROWS

# Aleotti et al., "Learning End-To-End Scene Flow from Sparse Supervision" (DWARF), AAAI 2020, Table 2:
# "Impact of knowledge distillation and its scheduling on 40 images from KITTI training set" (outliers, %).
PAPER_TABLE2 = {
    "Gt": {"F1-All": 18.53, "D1-All": 4.58, "D2-All": 9.32, "SF-All": 20.85},
    "Px": {"F1-All": 20.71, "D1-All": 3.94, "D2-All": 9.14, "SF-All": 23.07},
    "Px+Gt": {"F1-All": 20.47, "D1-All": 3.91, "D2-All": 9.43, "SF-All": 23.01},
    "Px→Gt": {"F1-All": 16.75, "D1-All": 4.22, "D2-All": 8.26, "SF-All": 19.00},
}
COLS = tuple(COLUMNS)


def aggregate(cells: list[dict]) -> list[dict]:
    """Rows in table order: per column mean, sample std (0 for one seed), min, max and the per-seed values."""
    rows = []
    for row in ROWS:
        mine = sorted((c for c in cells if c["row"] == row.key), key=lambda c: c["seed"])
        if not mine:
            continue
        stats = {}
        for col in mine[0]["scores"]:
            vals = [c["scores"][col] for c in mine]
            stats[col] = {"mean": statistics.fmean(vals), "std": statistics.stdev(vals) if len(vals) > 1 else 0.0,
                          "min": min(vals), "max": max(vals), "seeds": vals}
        rows.append({"row": row.key, "label": row.label, "seeds": [c["seed"] for c in mine], "stats": stats,
                     "paper": PAPER_TABLE2.get(row.label)})
    return rows


def ranking(rows: list[dict]) -> dict:
    """Best row (lowest mean) per column, and the paper's."""
    out = {}
    for col in COLS:
        ours = [r for r in rows if col in r["stats"]]
        best = min(ours, key=lambda r: r["stats"][col]["mean"]) if ours else None
        paper = min(PAPER_TABLE2, key=lambda k: PAPER_TABLE2[k][col])
        out[col] = {"ours": best["label"] if best else None, "paper": paper}
    return out


EXACT_SPLITS = 200_000  # up to 10 seeds against 10 (184,756 splits) the test enumerates every split


def permutation_p(a: list[float], b: list[float]) -> float:
    """Two-sided permutation test of mean(a) = mean(b): the share of the ways to split the pooled values into groups
    of len(a) and len(b) whose means differ at least as much as the observed ones. No distribution is assumed,
    which matters with a handful of seeds. Exact up to ``EXACT_SPLITS`` splits, where its smallest possible value is
    2 / C(n_a + n_b, n_a) (0.1 for 3 against 3 seeds, 0.0022 for 6 against 6: few seeds cannot show a difference
    however large); beyond, ``EXACT_SPLITS`` random splits (seeded, so a table reads the same each time) estimate
    it as (hits + 1) / (draws + 1)."""
    pooled, n = np.asarray([*a, *b], dtype=np.float64), len(a)
    k = len(pooled)
    exact = math.comb(k, n) <= EXACT_SPLITS
    if exact:
        groups = np.array(list(itertools.combinations(range(k), n)), dtype=np.int64).reshape(-1, n)
    else:
        groups = np.argsort(np.random.default_rng(0).random((EXACT_SPLITS, k)), axis=1)[:, :n]
    sums = pooled[groups].sum(axis=1)
    diffs = np.abs(sums / n - (pooled.sum() - sums) / (k - n))
    return _share_as_extreme(diffs, abs(statistics.fmean(a) - statistics.fmean(b)), exact)


def _share_as_extreme(stats: np.ndarray, observed: float, exact: bool) -> float:
    """p of a resampling test: the share of the resampled ``stats`` at least as extreme as ``observed``, exact when
    they are every resampling, else (hits + 1) / (draws + 1). The same resampling summed in another order differs
    in the last bits, and must count as at least as extreme."""
    hits = int((stats >= observed - 1e-9 * max(1.0, observed)).sum())
    return hits / len(stats) if exact else (hits + 1) / (len(stats) + 1)


def paired_p(diffs: list[float]) -> float:
    """Two-sided sign-flip test of mean(diffs) = 0 for paired differences (two settings on the same seeds, each
    seed's pair sharing what the seed decides): the share of the 2ⁿ ways to flip their signs whose |mean| is at
    least the observed one. Exact up to ``EXACT_SPLITS`` patterns (n ≤ 17), where its smallest possible value is
    2 / 2ⁿ (0.031 for 6 seeds); beyond, ``EXACT_SPLITS`` seeded random patterns estimate it as (hits + 1) /
    (draws + 1)."""
    d, n = np.asarray(diffs, dtype=np.float64), len(diffs)
    if n == 0:
        return 1.0  # no pairs: nothing shown
    exact = 2**n <= EXACT_SPLITS
    if exact:
        signs = 1 - 2 * ((np.arange(2**n)[:, None] >> np.arange(n)) & 1)
    else:
        signs = 1 - 2 * np.random.default_rng(0).integers(0, 2, (EXACT_SPLITS, n))
    return _share_as_extreme(np.abs(signs @ d) / n, abs(float(d.mean())), exact)


def compare(rows: list[dict], a: str, b: str) -> dict:
    """Row ``a`` against row ``b`` per column: the difference of their means (a − b, points; < 0: a is better) and
    the permutation test's p over their seeds' values."""
    by = {r["label"]: r["stats"] for r in rows}
    out = {}
    for col in COLS:
        if col in by.get(a, {}) and col in by.get(b, {}):
            x, y = by[a][col]["seeds"], by[b][col]["seeds"]
            out[col] = {"delta": statistics.fmean(x) - statistics.fmean(y), "p": permutation_p(x, y),
                        "seed_counts": [len(x), len(y)]}
    return out


def _cell(s: dict | None) -> str:
    if s is None:
        return "–"
    return f"{s['mean']:.2f} ± {s['std']:.2f}" if len(s["seeds"]) > 1 else f"{s['mean']:.2f}"


def markdown(rows: list[dict], quality: list[dict], header: str) -> str:
    """The table: our mean ± std (seeds) beside the paper's number, one row per schedule, then label quality."""
    lines = [header, "", "| schedule | " + " | ".join(f"{c} (ours) | {c} (paper)" for c in COLS) + " | seeds |",
             "|---|" + "---:|---:|" * len(COLS) + "---|"]
    for r in rows:
        paper = r["paper"] or {}
        cells = " | ".join(f"{_cell(r['stats'].get(c))} | {paper.get(c, '–')}" for c in COLS)
        lines.append(f"| {r['label']} | {cells} | {len(r['seeds'])} |")
    for q in quality:
        cells = " | ".join(f"{q['scores'][c]:.2f} | –" if c in q["scores"] else "– | –" for c in COLS)
        lines.append(f"| {q['label']} | {cells} | – |")
    lines += ["", "Outlier rates in % (devkit: > 3 px and > 5 %), All = occ GT, on the held-out sequences; "
              "label-quality rows score the training proxies themselves against the synthetic dense GT "
              "(density = share of pixels the labels cover: " + ", ".join(
                  f"{q['label']} {100 * q['density']:.1f} %" for q in quality) + ")."]
    return "\n".join(lines) + "\n"
