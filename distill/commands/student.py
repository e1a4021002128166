"""``distill student info``: parameters and FLOPs of a DWARF variant."""

from __future__ import annotations

import json

import typer

from distill.errors import ConfigError


def _parse_size(text: str) -> tuple[int, int]:
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise ConfigError(f"--size must look like HxW (e.g. 384x1280), got {text!r}") from None
    return h, w


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="The DWARF student: architecture facts.", no_args_is_help=True)

    @group.command("info")
    def info(
        variant: str = typer.Option("full", "--variant", help="full | dense-3dcorr | dense | baseline | tiny"),
        size: str = typer.Option("384x1280", "--size", help="input HxW (multiples of 64)"),
        as_json: bool = typer.Option(False, "--json", help="print JSON instead of a table"),
    ) -> None:
        """Parameters and FLOPs (FlopCounterMode for convs + analytic correlation FLOPs) of one forward pass."""
        import torch

        from students.dwarf.info import student_info

        torch.set_num_threads(min(4, torch.get_num_threads()))
        d = student_info(variant, _parse_size(size))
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

    app.add_typer(group, name="student")
