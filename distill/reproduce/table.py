"""The paper's Table 2 (cited constant), aggregation of cells into rows, and the markdown / text layout."""

from __future__ import annotations

import statistics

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
