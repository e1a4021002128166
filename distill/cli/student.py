"""``distill student info|list``: parameters and FLOPs of a DWARF variant; the shipped pre-trained students."""

from __future__ import annotations

import json

import typer

from distill.cli._choices import Variant
from distill.errors import ConfigError


def _parse_size(text: str) -> tuple[int, int]:
    """``WxH`` (width first, as the configs' [W, H]) → (W, H), both multiples of 64 up to a crop's largest side."""
    try:
        w, h = (int(v) for v in text.lower().replace("×", "x").split("x"))
    except ValueError:
        raise ConfigError(f"--size must look like WxH (e.g. 1280x384), got {text!r}") from None
    if w <= 0 or h <= 0 or w % 64 or h % 64:
        raise ConfigError(f"--size must be positive multiples of 64 (WxH), got {text!r}")
    from distill.checks import Range, check_value
    from distill.training.stages import MAX_SIDE

    check_value((w, h), Range(64, MAX_SIDE), "--size")  # sides as a crop's
    return w, h


def list_cmd(
    as_json: bool = typer.Option(False, "--json", help="Print JSON: one object per student (sizes in bytes, "
                                 "scores in % outliers)."),
) -> None:
    """List the shipped pre-trained students: name, when to use it, size, trained scale (W×H px), sha256, recipe,
    held-out scores.

    Any of the names (or a record's own, the aliases) works wherever a checkpoint's path does: train --init,
    predict --checkpoint, distill.load_student. Each file's sha256 is checked against its record here.
    """
    from distill.student.pretrained import describe

    students = describe()
    if as_json:
        typer.echo(json.dumps(students, indent=1, ensure_ascii=False))
        return
    _students_report(students)


def info(
    variant: Variant = typer.Option(Variant.FULL, "--variant", help="The DWARF variant to describe."),
    size: str = typer.Option("1280x384", "--size", help="Input size WxH in px, width first as in the configs' "
                             "[W, H]; multiples of 64."),
    as_json: bool = typer.Option(False, "--json", help="Print JSON instead of a table (size as [W, H])."),
) -> None:
    """Print a DWARF variant's parameters (per part) and the FLOPs of one forward pass.

    FLOPs: convolutions and matmuls as torch's FlopCounterMode counts them, plus the correlations' analytic
    count.
    """
    import torch

    from distill.student.info import student_info

    torch.set_num_threads(min(4, torch.get_num_threads()))
    w, h = _parse_size(size)
    d = {**student_info(variant.value, (h, w)), "size": [w, h]}
    if as_json:
        typer.echo(json.dumps(d, indent=2))
        return
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"DWARF {variant} at {d['size'][0]}x{d['size'][1]}, batch 1")
    t.add_column("item")
    t.add_column("value", justify="right")
    t.add_row("parameters", f"{d['params']:,}")
    for name, n in d["params_by_part"].items():
        t.add_row(f"  {name}", f"{n:,}")
    t.add_row("GFLOPs conv/matmul (FlopCounterMode)", f"{d['flops_counted'] / 1e9:.2f}")
    t.add_row("GFLOPs correlation (analytic)", f"{d['flops_correlation'] / 1e9:.2f}")
    t.add_row("GFLOPs total", f"{d['flops_total'] / 1e9:.2f}")
    Console().print(t)


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="The DWARF student: architecture facts and the shipped pre-trained students.",
                        no_args_is_help=True)
    group.command("list")(list_cmd)
    group.command("info")(info)
    app.add_typer(group, name="student")


def _students_report(students: list[dict]) -> None:
    """The shipped students as a table of scores, then one line each on when to use it and how it was made."""
    from rich.console import Console
    from rich.table import Table

    console = Console(width=160)
    t = Table(title="shipped students (held-out synthetic pairs, % outliers as the devkit counts them)")
    for col in ("name", "aliases", "MB", "trained at", "D1-all", "D2-all", "Fl-all", "SF-all", "sha256"):
        t.add_column(col, justify="right" if col not in ("name", "aliases", "sha256") else "left")
    for d in students:
        sc = d["scores"]
        t.add_row(d["name"] + (" (default)" if d["default"] else ""), ", ".join(d["aliases"]),
                  f"{d['bytes'] / 1e6:.1f}", f"{d['scale']['width']}×{d['scale']['height']}" if d["scale"] else "-",
                  *(f"{sc[k]:.2f}" for k in ("D1-all", "D2-all", "Fl-all", "SF-all")),
                  d["sha256"][:16])
    console.print(t, markup=False, highlight=False)
    for d in students:
        console.print(f"{d['name']}: {d['when']}. Recipe: {d['recipe']}", markup=False, highlight=False)
