"""``distill reproduce table2``: the paper's Table 2 (Gt, Px, Px+Gt, Px→Gt) plus a masked row and label quality."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Reproduce the paper's experiments.", no_args_is_help=True)
    app.add_typer(group, name="reproduce")

    @group.command("table2")
    def table2(
        out: Path = typer.Option(..., "--out", help="Output folder (resumable: finished cells are skipped)."),
        preset: str = typer.Option("smoke", "--preset", help="smoke | cpu | paper"),
        root: Path = typer.Option(None, "--root", help="KITTI root; omitted (smoke, cpu): a synthetic tree in OUT."),
        teacher: str = typer.Option(None, "--teacher", help="Proxy teacher (registry name or module:Class)."),
        teacher_weights: Path = typer.Option(None, "--teacher-weights", help="weights=PATH for netdef teachers."),
        seeds: int = typer.Option(None, "--seeds", help="Seeds per cell (default: the preset's)."),
        init: Path = typer.Option(None, "--init", help="Initial weights (default: pre-train; paper: required)."),
        device: str = typer.Option("cpu", "--device", help="cpu | cuda"),
        as_json: bool = typer.Option(False, "--json", help="Print results.json instead of the table."),
    ) -> None:
        """Generate what is missing, train every cell, evaluate the held-out pairs, print the table."""
        import json

        from rich.console import Console

        from distill.reproduce import Table2Request, reproduce_table2

        if seeds is not None and seeds < 1:
            from manifests.errors import ConfigError

            raise ConfigError(f"--seeds must be >= 1, got {seeds}")
        console = Console(stderr=True)
        req = Table2Request(preset=preset, out=out, root=root, teacher=teacher, teacher_weights=teacher_weights,
                            seeds=seeds, init=init, device=device)
        res = reproduce_table2(req, log=lambda s: console.print(s, highlight=False, markup=False))
        if as_json:
            typer.echo(json.dumps({k: v for k, v in res.items() if k != "markdown"}, indent=1, ensure_ascii=False))
        else:
            typer.echo(res["markdown"], nl=False)
            typer.echo(f"results: {out / 'results.json'}  chart: {out / 'table2.png'}  "
                       f"cells skipped (already done): {res['cells_skipped']}/{len(res['cells'])}")
