"""``distill report PATH --out DIR``: a static page folder (index.html and its images) for a label set, a training
run or a Table 2 / gt-scarcity folder, which opens from the file system."""

from __future__ import annotations

from pathlib import Path

import typer


def report(
    path: Path = typer.Argument(..., help="A label set (LABELS, distill generate), a training run (RUN, distill "
                                "train) or a table folder (distill reproduce table2|gt-scarcity --out DIR): told "
                                "apart by what it holds."),
    out: Path = typer.Option(..., "--out", help="Folder to write: index.html and its images."),
    panels: int = typer.Option(3, "--panels", min=0, max=50, help="How many sample panels (GT, label, error per "
                               "quantity) a label set's page draws."),
) -> None:
    """Write a static page of PATH into --out: index.html with inline CSS and its images beside it, no script and no
    external resource, so it opens from the file system. A label set's page: the manifest's facts, coverage per
    sequence, quality against GT, sample panels, failed samples. A run's: final scores, curves, checkpoints'
    provenance, the config. A table's: the table, its charts, per-cell convergence, the verdict, the recipe."""
    import sys

    import distill.checks as _checks
    from distill.report import write_report

    _checks.out_dir(out, "--out")
    res = write_report(path, out, panels)
    print(f"wrote {res['index']}: {res['kind']} page, {len(res['images'])} image(s)", file=sys.stderr)


def register(app: typer.Typer) -> None:
    app.command("report")(report)
