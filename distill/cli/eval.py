"""``distill eval --root KITTI | --gt GT_FOLDER --pred DIR [--obj-map DIR] [--json|--csv] [--write-stats DIR]``:
devkit-exact scores."""

from __future__ import annotations

from pathlib import Path

import typer

from distill.cli._gt import gt_folder

# Row labels of the table: the leaderboard's names for the devkit's stats files.
_LABELS = {
    "disp_noc_0": "D1 noc", "disp_occ_0": "D1 all", "disp_noc_1": "D2 noc", "disp_occ_1": "D2 all",
    "flow_noc": "Fl noc", "flow_occ": "Fl all", "scene_flow_noc": "SF noc", "scene_flow_occ": "SF all",
}  # fmt: skip


def _table(result) -> None:
    from rich.console import Console
    from rich.table import Table

    from distill.metrics import RATE_NAMES

    out = Console(width=140, soft_wrap=False) if not Console().is_terminal else Console()
    obj = str(result.obj_map_dir) if result.obj_map_dir else "none (all background)"
    table = Table(title=f"{result.pred_dir}  vs  {result.gt_dir}  ({len(result.sequences)} images; obj_map: {obj})")
    table.add_column("metric")
    table.add_column("stats file")
    for name in RATE_NAMES:
        table.add_column(name.replace("_est", " est"), justify="right")
    table.add_column("EPE px", justify="right")
    for m in result.metrics:
        r = result.rates(m)
        epe = "" if m.startswith("scene_flow") else f"{result.epe(m):.4f}"
        table.add_row(_LABELS[m], f"stats_{m}.txt", *(f"{100 * r[k]:.4f} %" for k in RATE_NAMES), epe)
    out.print(table)
    out.print("outlier rates in % of the GT pixels (> 3 px and > 5 %); 'est' = only pixels the submission covered; "
              "density = covered / GT pixels; missing estimates are filled as the devkit does; --json, --csv and "
              "the stats files hold the devkit's fractions (0.01 = 1 %)", highlight=False)
    for f in result.skipped:
        out.print(f"skipped: {f}/ (absent from {result.pred_dir})", highlight=False, markup=False)
    for note in result.notes:
        out.print(f"note: {note}", highlight=False, markup=False)


CSV_COLUMNS = ("metric", "name", "images", "bg", "bg_est", "fg", "fg_est", "all", "all_est", "density", "epe_px")


def _csv(result) -> str:
    """One header row, then one row per metric: the outlier fractions and density as in --json, EPE in px."""
    import csv
    import io

    from distill.metrics import RATE_NAMES

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_COLUMNS)
    for m in result.metrics:
        r = result.rates(m)
        epe = "" if m.startswith("scene_flow") else result.epe(m)
        w.writerow((m, _LABELS[m], len(result.sequences), *(r[k] for k in RATE_NAMES), epe))
    return buf.getvalue()


def eval_(
    root: Path = typer.Option(None, "--root", help="KITTI root (or a `distill synth` tree): its training split "
                              "is the GT. Give --root or --gt."),
    gt: Path = typer.Option(None, "--gt", help="A GT folder itself: data_scene_flow/training (disp_noc_0/ ...)."),
    pred: Path = typer.Option(..., "--pred", help="Predictions in the KITTI submission layout: "
                              "disp_0/, disp_1/, flow/ with <seq>_10.png (any subset of folders and ids)."),
    obj_map: Path = typer.Option(None, "--obj-map", help="obj_map folder for the bg/fg split "
                                 "(default: GT/obj_map when it exists, else every pixel is background)."),
    sequences: str = typer.Option(None, "--sequences", help="Only these ids, e.g. 0-159 or 2,3 "
                                  "(default: every id in the prediction folders)."),
    write_stats: Path = typer.Option(None, "--write-stats", help="Also write the devkit's stats_*.txt here."),
    threads: int = typer.Option(None, "--threads", min=1, max=1024,
                                help="Threads reading PNGs (default min(4, cores))."),
    as_json: bool = typer.Option(False, "--json", help="Print every number and raw counter as JSON."),
    as_csv: bool = typer.Option(False, "--csv", help="Print the rates as CSV: a header row, then one row "
                                "per metric (outlier fractions, density, EPE in px)."),
) -> None:
    """Score predictions with the KITTI 2015 devkit's metrics (D1, D2, Fl, SF; bg/fg/all; noc/all).

    Agrees with the official evaluate_scene_flow to the printed digit. Exit 1 on a missing file,
    a PNG of the wrong size, depth or channels (the message names the file).
    """
    import json
    import sys

    from distill.errors import ConfigError
    from distill.kitti import parse_sequences
    from distill.metrics import evaluate_dirs
    from distill.metrics import write_stats as write_stats_files

    if as_json and as_csv:
        raise ConfigError("--json and --csv: choose one")
    import distill.checks as _checks

    gt = gt_folder(root, gt)
    _checks.in_dir(pred, "--pred")
    if obj_map is not None:
        _checks.in_dir(obj_map, "--obj-map")
    if write_stats is not None:  # checked before scoring: a refusal after minutes of work helps nobody
        _checks.out_dir(write_stats, "--write-stats")
    if obj_map is None and (gt / "obj_map").is_dir():
        obj_map = gt / "obj_map"
    seqs = parse_sequences(sequences) if sequences else None
    from distill.progress import counter

    with counter("eval", "images", quiet=as_json or as_csv) as update:
        result = evaluate_dirs(gt, pred, obj_map, sequences=seqs, workers=threads, progress=update)
    if write_stats is not None:
        for p in write_stats_files(result, write_stats):
            print(f"wrote {p}", file=sys.stderr)
    if as_json:
        typer.echo(json.dumps(result.to_dict(), indent=2))
    elif as_csv:
        typer.echo(_csv(result), nl=False)
    else:
        _table(result)


def register(app: typer.Typer) -> None:
    app.command("eval")(eval_)
