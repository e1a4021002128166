"""``distill splits --root ROOT [--json]``: what a KITTI tree holds, per split, and everything wrong with it."""

from __future__ import annotations

from pathlib import Path

import typer


def _table(d) -> None:
    from rich.console import Console
    from rich.table import Table

    from distill.kitti import GT_FOLDERS

    out = Console(width=160, soft_wrap=False) if not Console().is_terminal else Console()
    table = Table(title=f"{d.root}  (layout: {d.layout})")
    for col in ("split", "samples", "usable", "sequences", "with GT", "GT folders", "sizes (W×H)", "calib"):
        table.add_column(col, justify="right" if col in ("samples", "usable", "with GT", "calib") else "left")
    for split in d.splits:
        s = d.summary(split)
        seqs = s["sequences"]
        seq_text = f"{len(seqs)} ({seqs[0]:06d}–{seqs[-1]:06d})" if seqs else "0"
        folders = ", ".join(f"{k}" if v == s["samples"] else f"{k} ({v})" for k, v in s["gt_folders"].items())
        absent = [k for k in GT_FOLDERS if k in s["gt_absent"]] if s["gt_folders"] else []
        if absent:
            folders += f"; absent: {', '.join(absent)}"
        sizes = ", ".join(f"{k.replace('x', '×')} ({v})" for k, v in s["sizes"].items())
        table.add_row(split, str(s["samples"]), str(s["usable"]), seq_text, str(s["with_gt"]), folders or "-",
                      sizes or "-", str(s["with_calib"]))
    out.print(table)
    for line in d.info:
        out.print(f"info: {line}", highlight=False, markup=False)
    problems = d.problems
    if problems:
        out.print(f"{len(problems)} problem(s), {len(d.unusable)} unusable sample(s):", highlight=False)
        for p in problems:
            out.print(f"  {p}", highlight=False, markup=False)
    else:
        out.print("no problems", highlight=False)


def splits(
    root: Path = typer.Option(..., "--root", help="KITTI root: holds data_scene_flow/, "
                              "data_scene_flow_multiview/, or an unpacked training/ (and testing/)."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON (summary, every sample, problems)."),
    headers_only: bool = typer.Option(False, "--headers-only", help="Read each PNG's header and end only (about "
                                      "a second for a 10,000-file tree), not its image data."),
) -> None:
    """List the KITTI splits under ROOT: samples, GT folders, image sizes and every problem.

    Checks every PNG's image data (chunk CRCs, the inflated size its header implies: a few ms a file) unless
    --headers-only. Exits 3 when any sample is unusable (or a split is empty), 1 when ROOT is missing, 2 when
    it is not a KITTI tree.
    """
    import json

    from distill.errors import EXIT_FAILED_SAMPLES
    from distill.kitti import discover

    d = discover(root, data=not headers_only)
    if as_json:
        typer.echo(json.dumps(d.to_dict(), indent=2))
    else:
        _table(d)
    # An empty split is as unusable as a broken sample: nothing downstream can run on it.
    if d.unusable or any(not samples for samples in d.splits.values()):
        raise typer.Exit(EXIT_FAILED_SAMPLES)


def register(app: typer.Typer) -> None:
    app.command("splits")(splits)
