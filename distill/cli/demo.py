"""``distill demo OUT``: the main job end to end on the embedded synthetic data (distill.reproduce.demo)."""

from __future__ import annotations

import json
from pathlib import Path

import typer


def demo(
    out: Path = typer.Argument(..., help="Output folder (created; an earlier demo's is resumed): kitti/, "
                               "labels/, run/, pred/, panel_000003.png."),
    student: str = typer.Option(None, "--student", help="The start of the fine-tuning: a shipped student's "
                                "name (`distill student list`; default tiny-synthetic) or a checkpoint's path."),
    as_json: bool = typer.Option(False, "--json", help="Print the result as JSON (scores in %, the learning "
                                 "curve, paths, seconds)."),
) -> None:
    """Run the demo on the CPU, no download: a synthetic KITTI tree, OpenCV proxy labels and the GT, their
    checks and quality, Px→Gt fine-tuning of a shipped student, predictions, devkit scores and a picture.

    Progress goes to stderr, one "== i/9" line per step; the final scores (D1, D2, Fl, SF outliers in %) to
    stdout. Exit codes: 0 ok, 1 a step failed, 2 usage (e.g. OUT is a file).
    """
    from distill.reproduce.demo import run_demo

    result = run_demo(out, student=student)
    if as_json:
        typer.echo(json.dumps(result.to_dict(), indent=1))
        return
    typer.echo("  ".join(f"{k} {v:.2f} %" for k, v in result.scores.items() if k.endswith("-all")))


def register(app: typer.Typer) -> None:
    app.command("demo")(demo)
