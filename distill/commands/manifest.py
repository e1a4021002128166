"""``distill manifest show|stats|verify|quality LABELS``: inspect, check and score a labels folder."""

from __future__ import annotations

import json
from pathlib import Path

import typer

manifest_app = typer.Typer(help="Inspect, verify and score a LABELS folder written by `distill generate`.",
                           no_args_is_help=True)


def _table(rows: list[dict], cols: tuple[str, ...]) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(*cols)
    for r in rows:
        t.add_row(*("" if r.get(c) is None else (f"{r[c]:.3f}" if isinstance(r[c], float) else str(r[c]))
                    for c in cols))
    Console(width=200).print(t)


@manifest_app.command("show")
def show_cmd(
    labels: Path = typer.Argument(..., help="LABELS folder"),
    split: str = typer.Option(None, "--split"),
    sequences: str = typer.Option(None, "--sequences", help="e.g. 0-159"),
    source: str = typer.Option(None, "--source", help="gt or a teacher name"),
    status: str = typer.Option(None, "--status", help="ok | failed"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """List manifest rows, filtered by split, sequence range, source and status."""
    from distill.commands._checks import labels_dir
    from distill.generate.inspect import SHOW_COLUMNS, show
    from distill.kitti import parse_sequences

    labels_dir(labels)
    rows = show(labels, split, parse_sequences(sequences) if sequences else None, source, status)
    if as_json:
        typer.echo(json.dumps(rows, indent=1, default=str))
    else:
        _table(rows, SHOW_COLUMNS)


@manifest_app.command("stats")
def stats_cmd(labels: Path = typer.Argument(...), as_json: bool = typer.Option(False, "--json")) -> None:
    """Counts per split and source, bytes, valid fractions, value ranges, throughput."""
    from distill.commands._checks import labels_dir
    from distill.generate.inspect import stats

    s = stats(labels_dir(labels))
    if as_json:
        typer.echo(json.dumps(s, indent=1))
        return
    _table(s.pop("by_split_source_status"), ("split", "source", "status", "samples"))
    comps = s.pop("components")
    _table([{"component": k, **v} for k, v in comps.items()], ("component", "valid_fraction_mean", "min", "max"))
    for k, v in s.items():
        typer.echo(f"{k:18s} {v}")


@manifest_app.command("verify")
def verify_cmd(labels: Path = typer.Argument(...), as_json: bool = typer.Option(False, "--json")) -> None:
    """Check shards (presence, sha256, chunk checksums), read every row back, no orphans/duplicates."""
    from distill.commands._checks import labels_dir
    from distill.errors import EXIT_FAILURE
    from distill.generate.inspect import verify

    v = verify(labels_dir(labels))
    if as_json:
        typer.echo(json.dumps(v, indent=1))
    else:
        for p in v["problems"]:
            typer.echo(f"problem: {p}")
        typer.echo(f"{'ok' if v['ok'] else 'FAILED'}: {v['samples']} samples, {v['shards']} shards, "
                   f"{len(v['problems'])} problems")
    if not v["ok"]:
        raise typer.Exit(EXIT_FAILURE)


@manifest_app.command("quality")
def quality_cmd(
    labels: Path = typer.Argument(...),
    split: str = typer.Option(None, "--split"),
    source: str = typer.Option(None, "--source"),
    as_json: bool = typer.Option(False, "--json"),
) -> None:
    """Devkit outlier rates of the labels against GT, wherever the sample has GT."""
    from distill.commands._checks import labels_dir
    from distill.generate.quality import quality

    q = quality(labels_dir(labels), split, source)
    if as_json:
        typer.echo(json.dumps(q, indent=1))
        return
    _table(q["results"], ("source", "metric", "bg", "fg", "all", "density"))
    typer.echo(f"scored {q['scored']}; skipped (no GT) {q['skipped_without_gt']}")


def register(app: typer.Typer) -> None:
    app.add_typer(manifest_app, name="manifest")
