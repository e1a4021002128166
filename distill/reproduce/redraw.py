"""Redraw a results folder's charts from its JSON: OUT/table2.png and OUT/curves.png from OUT/results.json,
OUT/scarcity.png from OUT/scarcity.json (as `distill reproduce table2` / `gt-scarcity` draw them)."""

from __future__ import annotations

import json
from pathlib import Path

from distill.reproduce.chart import curves_title, table_title, write_chart, write_curves
from distill.reproduce.scarcity import scarcity_title, write_scarcity


def redraw(folder: Path, preset: str | None = None) -> list[Path]:
    """The PNGs written into ``folder``: those its results.json and scarcity.json give (curves.png only when the
    cells carry learning curves). ``preset``: the preset the titles name (default: the one the JSON names)."""
    folder, written = Path(folder), []
    table = folder / "results.json"
    if table.exists():
        r = json.loads(table.read_text(encoding="utf-8"))
        name, seeds, heldout = preset or r["preset"], len(r["seeds"]), len(r["heldout"])
        written.append(write_chart(folder / "table2.png", r["rows"],
                                   table_title(name, r["variant"], seeds, heldout, r["teacher"])))
        if any(c.get("curve") for c in r["cells"]):
            written.append(write_curves(folder / "curves.png", r["cells"], curves_title(name, seeds, heldout)))
    sweep = folder / "scarcity.json"
    if sweep.exists():
        s = json.loads(sweep.read_text(encoding="utf-8"))
        title = scarcity_title(preset or s["preset"], s["variant"], len(s["seeds"]), len(s["heldout"]))
        written.append(write_scarcity(folder / "scarcity.png", s["points"], title))
    return written
