"""The page of a Table 2 or gt-scarcity folder (``distill reproduce table2|gt-scarcity --out DIR``): the table
(results.json's rows, scarcity.json's points), the charts (the folder's PNGs, copied), per-cell convergence (the
cells' records), the verdict (results.json's ``conclusions`` and ``ranking``) and the recipe (table2_recipe.toml,
scarcity_recipe.toml where present)."""

from __future__ import annotations

import json
from pathlib import Path

from distill.labels.errors import DataError
from distill.report.html import Page, Raw, escape, text, verdict

RESULTS, SCARCITY, TABLE_MD = "results.json", "scarcity.json", "table.md"
RECIPES = {"table2_recipe.toml": "table2", "scarcity_recipe.toml": "gt-scarcity"}
CHARTS = {  # file -> caption; other PNGs of the folder follow under their own names
    "table2.png": "Table 2: held-out outlier rates per schedule (mean over seeds, min–max whiskers), and the paper's",
    "curves.png": "learning curves of the cells: held-out outlier rates against the training step",
    "scarcity.png": "GT scarcity: held-out outlier rates against the number of GT sequences",
}
DEFAULT_COLUMNS = ("F1-All", "D1-All", "D2-All", "SF-All")


def is_table(path: Path) -> bool:
    return (path / RESULTS).is_file() or (path / SCARCITY).is_file()


def _load(path: Path) -> dict | None:
    if not path.is_file():
        return None
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DataError(path, f"not readable JSON ({e})") from e
    if not isinstance(data, dict):
        raise DataError(path, "not a JSON object")
    return data


def columns(results: dict) -> tuple[str, ...]:
    """The metrics the table shows: the paper's columns, else the "-All" scores of the first row."""
    paper = results.get("paper") or {}
    first = next(iter(paper.values()), None) if paper else None
    if first:
        return tuple(first)
    stats = (results.get("rows") or [{}])[0].get("stats", {})
    return tuple(k for k in stats if k.endswith("-All")) or DEFAULT_COLUMNS


def mean_pm(s: dict | None) -> str:
    """"6.15 ± 0.06" (mean ± std over seeds), "6.15" with one seed, "–" without."""
    if not s or s.get("mean") is None:
        return "–"
    std = s.get("std")
    return f"{s['mean']:.2f} ± {std:.2f}" if std is not None and len(s.get("seeds", ())) > 1 else f"{s['mean']:.2f}"


def _table2(page: Page, results: dict) -> None:
    cols = columns(results)
    paper = results.get("paper") or {}
    header = ["schedule"] + [h for c in cols for h in (f"{c} (ours)", f"{c} (paper)")] + ["seeds"]
    rows = []
    for r in results.get("rows", []):
        ref = paper.get(r.get("label"), {})
        cells = [mean_pm(r.get("stats", {}).get(c)) for c in cols]
        rows.append([r.get("label")] + [v for c, ours in zip(cols, cells, strict=True)
                                        for v in (ours, text(ref.get(c)))] + [len(r.get("seeds", ()))])
    for q in results.get("label_quality", []):
        scores = q.get("scores", {})
        rows.append([q.get("label")] + [v for c in cols for v in (text(scores.get(c)), "–")] + ["–"])
    page.table(header, rows)


def _scarcity(page: Page, sc: dict) -> None:
    points = sc.get("points", [])
    cols = [c for c in DEFAULT_COLUMNS if any(c in p.get("stats", {}) for p in points)]
    header = ["schedule", "GT sequences"] + [f"{c} mean (min–max)" for c in cols] + ["seeds"]
    rows = []
    for p in points:
        vals = []
        for c in cols:
            s = p.get("stats", {}).get(c)
            vals.append(f"{s['mean']:.2f} ({s['min']:.2f}–{s['max']:.2f})" if s else "–")
        rows.append([p.get("label"), p.get("gt_count"), *vals, len(next(iter(p.get("stats", {}).values()),
                                                                       {}).get("seeds", ()))])
    page.table(header, rows)


def _value(v: object) -> object:
    return verdict(v) if isinstance(v, bool) else v if isinstance(v, int | float) or v is None else text(v)


def _verdict(page: Page, results: dict) -> None:
    """results.json's conclusions: a scalar is a fact; a dict of scalars a one-row table; a dict of dicts a table
    with one row per key (e.g. per metric)."""
    conclusions = results.get("conclusions") or {}
    if not conclusions:
        page.p("results.json holds no conclusions.")
    scalars = [(k, _value(v)) for k, v in conclusions.items() if not isinstance(v, dict)]
    if scalars:
        page.facts(scalars, decimals=3)
    for k, v in conclusions.items():
        if not isinstance(v, dict):
            continue
        page.h3(k)
        if all(isinstance(x, dict) for x in v.values()):
            cols = list(dict.fromkeys(c for x in v.values() for c in x))
            page.table([""] + cols, [[r] + [_value(x.get(c)) for c in cols]
                                                          for r, x in v.items()], decimals=3)
        else:
            page.table(list(v), [[_value(x) for x in v.values()]], decimals=3)
    ranking = results.get("ranking") or {}
    if ranking:
        page.h3("best schedule per metric (ranking)")
        page.table(["metric", "ours", "paper"], [[m, r.get("ours"), r.get("paper")] for m, r in ranking.items()])


def _inline(value: object) -> object:
    """A dict as "key value · key value" (numbers to one decimal), a list as "a, b, c"; other values as they are."""
    if isinstance(value, dict):
        return " · ".join(f"{k} {_inline(v)}" for k, v in value.items())
    if isinstance(value, list | tuple):
        return ", ".join(str(_inline(v)) for v in value)
    if isinstance(value, float):
        return f"{value:.1f}"
    return value


def _stages(stages: list | None) -> Raw | str:
    """One line per stage: its tail's first step and its verdict."""
    if not stages:
        return "–"
    return Raw("<br>".join(f"{escape(text(st.get('tail_from')))}: {verdict(st.get('converged'))}" for st in stages))


def _convergence(page: Page, name: str, data: dict) -> None:
    cells = data.get("cells") or []
    if not cells:
        page.p(f"{name} holds no cell records.")
        return
    metrics = [c for c in DEFAULT_COLUMNS if any(c in (cell.get("scores") or {}) for cell in cells)]
    slopes = sorted({k for cell in cells for k in (cell.get("convergence") or {}) if k not in
                     ("tail_from", "converged", "stages")})
    staged = any("stages" in (cell.get("convergence") or {}) for cell in cells)
    header = (["cell", "seed", "converged", "tail from step"] + [f"{s} tail gain" for s in slopes]
              + (["per stage: tail from, converged"] if staged else []) + metrics + ["train s", "reused"])
    rows = []
    for cell in cells:
        conv = cell.get("convergence") or {}
        key = cell.get("key") or {}
        label = cell.get("label") or key.get("row")
        if key.get("gt_count") is not None or cell.get("gt_count") is not None:
            label = f"{label}, {key.get('gt_count', cell.get('gt_count'))} GT seq."
        rows.append([label, cell.get("seed", key.get("seed")), verdict(conv.get("converged")), conv.get("tail_from")]
                    + [conv.get(s) for s in slopes] + ([_stages(conv.get("stages"))] if staged else [])
                    + [(cell.get("scores") or {}).get(m) for m in metrics]
                    + [(cell.get("seconds") or {}).get("train"), verdict(cell.get("skipped"))])
    page.table(header, rows)
    page.p("tail gain: the relative drop of the held-out rate along the least-squares line over the convergence "
           "window (the last fifth of the stage's steps, from 'tail from step' on; of the last stage where there "
           "are several; distill.training.curves); converged: every gain is below the tolerance, in every stage; "
           "reused: the cell's result came from an earlier invocation on the same folder. Scores: held-out outlier "
           "rates in %.", note=True)


def table_page(path: Path, out: Path) -> Page:
    """The page of the table / sweep folder ``path``, its charts copied into ``out``."""
    results, sc = _load(path / RESULTS), _load(path / SCARCITY)
    main = results or sc or {}
    kind = "Table 2" if results else "GT scarcity"
    teacher = main.get("teacher")
    page = Page(out, f"{kind}: {path.name}", f"{path} · preset {main.get('preset')} · {main.get('variant')} student "
                f"· teacher {teacher}")
    page.section("table")
    if results:
        _table2(page, results)
        md = path / TABLE_MD
        if md.is_file():
            tail = [ln for ln in md.read_text(encoding="utf-8").splitlines()
                    if ln.strip() and not ln.startswith(("|", "**"))]
            for ln in tail:
                page.p(ln, note=True)
        page.p("ours: mean ± std over the seeds.", note=True)
    if sc:
        page.h3(f"GT scarcity ({SCARCITY})")
        _scarcity(page, sc)
    pngs = sorted(path.glob("*.png"), key=lambda p: (list(CHARTS).index(p.name) if p.name in CHARTS else 99, p.name))
    page.section("charts")
    if not pngs:
        page.p(f"{path} holds no charts (PNG files).")
    for png in pngs:
        page.copy_image(png, png.name, CHARTS.get(png.name, png.stem.replace("_", " ")))
    page.section("verdict")
    if results:
        converged = results.get("all_converged")
        page.facts([("all cells converged", verdict(converged) if converged is not None else None),
                    ("cells", len(results.get("cells") or [])),
                    ("cells reused from an earlier invocation", results.get("cells_skipped"))])
        _verdict(page, results)
    else:
        page.facts([("all cells converged", verdict(sc.get("all_converged")))])
    page.section("per-cell convergence")
    for name, data in ((RESULTS, results), (SCARCITY, sc)):
        if data:
            page.h3(name)
            _convergence(page, name, data)
    page.section("command and recipe")
    for fname, cmd in RECIPES.items():
        if (path / fname).is_file():
            page.p(f"distill reproduce {cmd} --preset {path / fname} --out DIR runs this recipe again ({fname}):")
            page.pre((path / fname).read_text(encoding="utf-8"))
    if not any((path / f).is_file() for f in RECIPES):
        cmd = "table2" if results else "gt-scarcity"
        page.p(f"The folder holds no recipe file ({', '.join(RECIPES)}); the command of its preset:")
        page.pre(f"distill reproduce {cmd} --preset {main.get('preset')} --out DIR")
    facts = [("preset", main.get("preset")), ("variant", main.get("variant")), ("seeds", main.get("seeds")),
             ("teacher", teacher), ("validation", main.get("split_note")), ("cost", main.get("preset_cost")),
             ("seconds", main.get("seconds")), ("machine", main.get("machine"))]
    page.facts([(k, _inline(v)) for k, v in facts if v is not None], decimals=1)
    return page
