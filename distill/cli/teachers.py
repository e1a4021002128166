"""``distill teachers list [--json]``: the registered label sources, their components, size, weights and status.

``teachers_app`` is the sub-group; other commands of the group (``import``) attach to it with
``@teachers_app.command(...)``. Listing never imports torch for the opencv teacher and never fails
because one teacher's module is missing: that row says ``unavailable: <reason>``. The status column says
``ok``, ``cannot label: <why>`` (a registered building block, refused by ``generate``) or ``unavailable``. A source
class's optional ``without_weights`` is what the weights column says when no weights are found.
"""

from __future__ import annotations

import json
from dataclasses import asdict

import typer

from distill.cli._choices import ImportTeacher

teachers_app = typer.Typer(help="List the teachers; import the released netdef and RAFT checkpoints.",
                           no_args_is_help=True)


def teacher_rows() -> list[dict]:
    """One dict per registered source: TeacherInfo fields plus ``available``, ``reason``, ``input`` and ``status``."""
    from distill.teachers.base import reads_files
    from distill.teachers.registry import describe_teacher, list_teachers, teacher_class, teacher_status

    rows = []
    for name in list_teachers():
        info = describe_teacher(name)
        if isinstance(info, str):
            rows.append({"name": name, "available": False, "reason": info, "status": info})
        else:
            cls = teacher_class(name)
            rows.append({**asdict(info), "available": True, "reason": None, "status": teacher_status(name),
                         "input": "label files" if reads_files(cls) else "images",
                         "without_weights": getattr(cls, "without_weights", None)})
    return rows


def _weights(row: dict) -> str:
    if not row["available"]:
        return row["reason"]
    if row["parameters"] == 0:
        return "none needed"
    if row["weights_loaded"]:
        return "loaded"
    if row["weights_available"]:
        return "available"
    return row.get("without_weights") or "not loaded (random init)"


@teachers_app.command("list")
def list_cmd(as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table.")) -> None:
    """List the label sources `generate --teacher` accepts: input, components, parameters, weights, status."""
    rows = teacher_rows()
    if as_json:
        typer.echo(json.dumps(rows, indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    table = Table("name", "input", "components", "parameters", "weights", "version", "status")
    for r in rows:
        comps = ",".join(r.get("components") or ()) or "-"
        params = f"{r['parameters']:,}" if r["available"] else "-"
        status = "unavailable" if not r["available"] else r["status"]  # the reason is in the weights column
        table.add_row(r["name"], r.get("input") or "-", comps, params, _weights(r), r.get("version") or "-", status)
    Console(width=160).print(table)


@teachers_app.command("import")
def import_cmd(
    name: ImportTeacher = typer.Argument(..., help="The net the checkpoint holds."),
    checkpoint: str = typer.Argument(..., help="netdef: TF checkpoint prefix, e.g. .../checkpoints/snapshot-200000; "
                                     "raft, raft-small: the .pth file (princeton-vl's or torchvision's); "
                                     "raft-stereo, raft-stereo-realtime: princeton-vl's .pth."),
    out: str = typer.Option(..., "--out", help="Safetensors file to write (atomically)."),
    as_json: bool = typer.Option(False, "--json", help="Print the import report as JSON."),
) -> None:
    """Convert a released netdef or RAFT checkpoint into a weights file the teachers load (for --teacher-weights).

    netdef: reads the TF1 checkpoint (.index + .data-*) without TensorFlow. raft, raft-small: reads princeton-vl's
    state dict (keys module.*) or torchvision's raft_large / raft_small one and maps its names. raft-stereo,
    raft-stereo-realtime: reads princeton-vl/RAFT-Stereo's state dict (keys module.*).
    """
    from distill.checks import out_file

    out_file(out, "--out")
    if name.value.startswith("raft"):
        from distill.teachers.raft.weights import import_checkpoint as import_raft

        rep = import_raft(name.value, checkpoint, out)
        row = {"teacher": rep.teacher, "out": str(rep.out), "format": rep.source_format, "tensors": rep.tensors,
               "parameters": rep.parameters, "sha256": rep.sha256, "dropped_duplicates": list(rep.dropped)}
        if as_json:
            typer.echo(json.dumps(row, indent=2))
        else:
            typer.echo(f"{rep.teacher}: {rep.tensors} tensors ({rep.source_format}), {rep.parameters:,} parameters "
                       f"-> {rep.out} (sha256 {rep.sha256[:16]}…, {len(rep.dropped)} duplicate copies dropped)")
        return
    from distill.teachers.netdef.importer import import_checkpoint

    report = import_checkpoint(name.value, checkpoint, out)
    for key in report.extras:  # listed before they are ignored (global_step, Adam slots, other nets)
        typer.echo(f"ignored extra variable: {key}", err=True)
    row = {"teacher": report.teacher, "out": str(report.out), "tensors": report.tensors,
           "parameters": report.parameters, "sha256": report.sha256, "ignored": list(report.extras)}
    if as_json:
        typer.echo(json.dumps(row, indent=2))
    else:
        typer.echo(f"{report.teacher}: {report.tensors} tensors, {report.parameters:,} parameters -> {report.out} "
                   f"(sha256 {report.sha256[:16]}…, {len(report.extras)} extra variables ignored)")


def register(app: typer.Typer) -> None:
    app.add_typer(teachers_app, name="teachers")
