"""``distill manifest show|stats|verify|quality LABELS``: inspect, check and score a labels folder."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from distill.cli._choices import Split, Status

manifest_app = typer.Typer(help="Inspect, verify and score a LABELS folder written by `distill generate`.",
                           no_args_is_help=True)

LABELS_HELP = "LABELS folder written by `distill generate`."
JSON_HELP = "Print JSON (every number, unrounded) instead of the report."
MB = 1e6


def _pct(x: float | None, decimals: int = 1) -> str:
    """A fraction as a percentage with ``decimals`` decimals ('' when unknown)."""
    return "" if x is None else f"{100 * x:.{decimals}f} %"


def _px(x: float | None) -> str:
    return "" if x is None else f"{x:.2f} px"


def _sps(x: float | None) -> str:
    return "" if x is None else f"{x:.3f} s/sample"


def _plain(t) -> None:
    """Print a rich Table without markup parsing (ids and paths may hold brackets)."""
    from rich.console import Console

    Console(width=200).print(t, markup=False, highlight=False)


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
    labels: Path = typer.Argument(..., help=LABELS_HELP),
    split: Split = typer.Option(None, "--split", help="Only samples of this split."),
    sequences: str = typer.Option(None, "--sequences", help="Only these sequences, e.g. 0-159 or 1,4,7-9."),
    source: str = typer.Option(None, "--source", help="Only this source: gt or a teacher's name."),
    status: Status = typer.Option(None, "--status", help="Only labelled (ok) or failed samples."),
    as_json: bool = typer.Option(False, "--json", help="Print every manifest column as JSON."),
) -> None:
    """List the samples of a label set: source, status, shard, valid share of each component, error."""
    from distill.checks import labels_dir
    from distill.generate.inspect import SHOW_COLUMNS, show
    from distill.kitti import parse_sequences

    labels_dir(labels)
    rows = show(labels, split.value if split else None, parse_sequences(sequences) if sequences else None, source,
                status.value if status else None)
    if as_json:
        typer.echo(json.dumps(rows, indent=1, default=str))
    else:
        _show_table(rows, SHOW_COLUMNS)


@manifest_app.command("stats")
def stats_cmd(labels: Path = typer.Argument(..., help=LABELS_HELP),
              as_json: bool = typer.Option(False, "--json", help=JSON_HELP)) -> None:
    """Summarise a label set: samples per split and source, size on disk, valid share and value range of
    each component, teacher time per sample."""
    from distill.checks import labels_dir
    from distill.generate.inspect import stats

    s = stats(labels_dir(labels))
    if as_json:
        typer.echo(json.dumps(s, indent=1))
        return
    _stats_report(s)


@manifest_app.command("verify")
def verify_cmd(labels: Path = typer.Argument(..., help=LABELS_HELP),
               root: Path = typer.Option(None, "--root", help="Also check that this KITTI tree holds the images "
                                         "the samples were labelled from (their sizes; default with --hash: the "
                                         "tree the rows record)."),
               hashes: bool = typer.Option(False, "--hash", help="Also compare the images' content (sha256, "
                                           "recorded at labelling) with the tree's: for trees whose images have "
                                           "the labelled sizes. Reads every image."),
               as_json: bool = typer.Option(False, "--json", help="Print the problems found as JSON.")) -> None:
    """Check that a label set is intact: every shard present with its sha256, every sample readable, every image
    path inside its KITTI root (symlinks followed), no unfinished repair.

    Also reports damaged chunks, orphan shards, duplicate ids and the samples left unlabelled. Exit 1 when
    anything is wrong (the message says which command repairs it), 3 when the set is intact but holds failed
    samples (generate retries them), 0 otherwise.
    """
    from distill.checks import labels_dir
    from distill.errors import EXIT_FAILED_SAMPLES, EXIT_FAILURE
    from distill.generate.inspect import verify

    if root is not None:
        from distill.checks import in_dir

        in_dir(root, "--root")
    v = verify(labels_dir(labels), tree=root, hashes=hashes)
    if as_json:
        typer.echo(json.dumps(v, indent=1))
    else:
        for p in v["problems"]:
            typer.echo(f"problem: {p}")
        for n in v["notes"]:
            typer.echo(f"note: {n}")
        typer.echo(f"{'ok' if v['ok'] else 'FAILED'}: {v['samples']} samples ({v['labelled']} labelled, "
                   f"{v['unlabelled']} unlabelled, {v['failed']} failed), {v['shards']} shards, "
                   f"{len(v['problems'])} problems")
    if not v["ok"]:
        raise typer.Exit(EXIT_FAILURE)
    if v["failed"]:
        raise typer.Exit(EXIT_FAILED_SAMPLES)


@manifest_app.command("repair")
def repair_cmd(
    labels: Path = typer.Argument(..., help=LABELS_HELP),
    root: Path = typer.Option(None, "--root", help="KITTI root to relabel from (default: the one the rows record)."),
    workers: int = typer.Option(0, "--workers", min=0, max=256, help="Local dask worker processes for the relabelling; "
                                "0 = in this process."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Only report what is damaged; change nothing."),
    as_json: bool = typer.Option(False, "--json", help="Print what was found and done as JSON."),
) -> None:
    """Repair a damaged label set: restore a lost manifest/CURRENT, relabel the samples of deleted, truncated
    or corrupt shards with the teacher and options the rows record, remove orphan shards; then verify.

    Exit 0 when verify passes afterwards, 3 when samples are left to relabel (the message says how), 1 when
    verify still fails.
    """
    import sys

    from distill.checks import labels_dir
    from distill.errors import EXIT_FAILED_SAMPLES, EXIT_FAILURE
    from distill.generate.repair import repair

    if root is not None:
        from distill.checks import in_dir

        in_dir(root, "--root")
    res = repair(labels_dir(labels), root, workers, dry_run, log=lambda s: print(s, file=sys.stderr))
    if as_json:
        typer.echo(json.dumps(res.to_dict(), indent=1))
    else:
        for rel, why in res.damaged.items():
            typer.echo(f"damaged: {rel}: {why}")
        for line in res.pending:
            typer.echo(f"left to relabel: {line}")
        for line in res.rebuilt:
            typer.echo(f"rebuilt from the shard files: {line}")
        for line in res.notes:
            typer.echo(f"note: {line}")
        if dry_run:
            typer.echo(f"dry run: {len(res.damaged)} damaged shards ({res.marked} samples), "
                       f"{len(res.removed)} orphan shards; nothing changed")
            return
        if not res.committed:
            typer.echo(f"the repair is unfinished ({labels}/REPAIR is kept): verify fails until "
                       f"`distill manifest repair {labels}` finishes it")
        restored = f"restored CURRENT (generation {res.restored_generation}); " if res.restored_generation else ""
        typer.echo(f"{restored}relabelled {res.relabelled} of {res.marked} samples of {len(res.damaged)} damaged "
                   f"shards, removed {len(res.removed)} shard files; verify {'ok' if res.ok else 'FAILED'}")
    if dry_run:
        return
    if res.pending:
        raise typer.Exit(EXIT_FAILED_SAMPLES)
    if not res.ok:
        raise typer.Exit(EXIT_FAILURE)


@manifest_app.command("quality")
def quality_cmd(
    labels: Path = typer.Argument(..., help=LABELS_HELP),
    split: Split = typer.Option(None, "--split", help="Only samples of this split."),
    source: str = typer.Option(None, "--source", help="Only this teacher's labels."),
    as_json: bool = typer.Option(False, "--json", help="Print the rates and counts as JSON."),
) -> None:
    """Score teacher labels against the KITTI GT with the devkit's outlier rates, where a sample has GT."""
    from distill.checks import labels_dir
    from distill.generate.quality import quality

    split_value = split.value if split else None
    q = quality(labels_dir(labels), split_value, source)
    reason = None if q["results"] else _unscored_reason(labels, split_value, source, q["skipped_without_gt"])
    if as_json:
        typer.echo(json.dumps({**q, "reason": reason}, indent=1))
        return
    if reason is not None:
        typer.echo(f"nothing to score: {reason}")
        return
    rates = ("bg", "fg", "all", "density")
    _table([{**r, **{k: _pct(r.get(k), 2) for k in rates}} for r in q["results"]], ("source", "metric", *rates))
    scored = ", ".join(f"{n} of {src}" for src, n in sorted(q["scored"].items()))
    typer.echo(f"outlier rates in % of the GT pixels (> 3 px and > 5 %) as the devkit counts them, density = "
               f"labelled / GT pixels (--json: the devkit's fractions); samples scored: {scored}; "
               f"without GT (skipped): {q['skipped_without_gt']}")


def _unscored_reason(labels: Path, split: str | None, source: str | None, without_gt: int) -> str:
    """One line on why ``quality`` scored nothing: only GT rows, no GT beside the labels, or no rows at all."""
    from distill.labels.store import LabelStore
    from distill.teachers.registry import labels_from_files

    rows = LabelStore(labels).table(split=split, source=source).to_pylist()
    if not rows:
        return "no labelled samples match the filters" if split or source else "the label set holds no samples"
    if all(labels_from_files(r["source"]) for r in rows):
        names = ", ".join(sorted({r["source"] for r in rows}))
        return f"the label set holds GT only (source {names}); quality scores teacher labels against GT"
    return (f"none of the {without_gt} teacher-labelled samples has GT in its KITTI tree (on real KITTI only "
            "pair 10->11 of the training split has GT; a synthetic tree has GT for every pair)")


def _show_table(rows: list[dict], cols: tuple[str, ...]) -> None:
    """Manifest rows as a table; valid shares as percentages."""
    from rich.table import Table

    t = Table(*(c.replace("valid_", "valid ") for c in cols))
    for r in rows:
        t.add_row(*(_pct(r.get(c)) if c.startswith("valid_") else ("" if r.get(c) is None else str(r[c]))
                    for c in cols))
    _plain(t)


def _stats_report(s: dict) -> None:
    """``manifest stats`` as a report: totals with units, then per-split counts, then per-component values."""
    from rich.table import Table

    per = f" ({s['bytes_per_sample'] / MB:.2f} MB/sample)" if s["bytes_per_sample"] else ""
    typer.echo(f"{s['labels']}: {s['samples']} samples ({s['ok']} ok, {s['failed']} failed) in {s['shards']} "
               f"shard(s), {s['bytes'] / MB:.1f} MB{per}")
    typer.echo(f"codec: {', '.join(s['codecs']) or '-'}")
    t = Table("split", "source", "status", "samples")
    for r in s["by_split_source_status"]:
        t.add_row(r["split"], r["source"], r["status"], str(r["samples"]))
    _plain(t)
    t = Table("component", "valid (mean)", "min", "max")
    for name, c in s["components"].items():
        t.add_row(name, _pct(c["valid_fraction_mean"]), _px(c["min"]), _px(c["max"]))
    _plain(t)
    th = s["throughput"]
    rate = th["samples_per_s_per_worker"]
    typer.echo(f"time: teacher {_sps(th['seconds_teacher_per_sample']) or '-'}, total "
               f"{_sps(th['seconds_total_per_sample']) or '-'}"
               + (f" ({rate:.2f} samples/s per worker)" if rate else ""))


def register(app: typer.Typer) -> None:
    app.add_typer(manifest_app, name="manifest")
