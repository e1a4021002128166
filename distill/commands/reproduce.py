"""``distill reproduce table2``: the paper's Table 2 (Gt, Px, Px+Gt, Px→Gt) plus a masked row and label quality."""

from __future__ import annotations

from pathlib import Path

import typer

from distill.commands._choices import DEVICE_HELP, Device, ReproducePreset, resolve_device


def _check_arguments(out: Path, root: Path | None, teacher: str | None, weights: Path | None, init: Path | None,
                     device: str) -> None:
    """Refuse what the run could not honour before it synthesises or labels anything (minutes of work)."""
    from distill.commands import _checks
    from distill.generate.worker import check_teacher_options, teacher_class
    from manifests.errors import DataError

    _checks.out_dir(out, "--out")
    _checks.device(device)
    if root is not None:
        _checks.in_dir(root, "--root")
    if init is not None:
        _checks.in_file(init, "--init")
    if weights is not None and not weights.exists():
        raise DataError(weights, "does not exist (--teacher-weights)")
    if teacher is not None and teacher != "gt":
        check_teacher_options(teacher, teacher_class(teacher), {"weights": str(weights)} if weights else {},
                              "--teacher-weights")


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Reproduce the paper's experiments.", no_args_is_help=True)
    app.add_typer(group, name="reproduce")

    @group.command("table2")
    def table2(
        out: Path = typer.Option(..., "--out", help="Output folder (resumable: finished cells are skipped)."),
        preset: ReproducePreset = typer.Option(ReproducePreset.SMOKE, "--preset", help="smoke (about a minute: a "
                                               "check that it runs), cpu (about an hour: 200 synthetic sequences, "
                                               "tiny student), paper (real KITTI, full student, 50k steps per "
                                               "cell: days of GPU time)."),
        root: Path = typer.Option(None, "--root", help="KITTI root; omitted (smoke, cpu): a synthetic tree in OUT."),
        teacher: str = typer.Option(None, "--teacher", help="Proxy teacher (registry name or module:Class)."),
        teacher_weights: Path = typer.Option(None, "--teacher-weights", help="Weights file for a netdef teacher "
                                             "(`distill teachers import`)."),
        seeds: int = typer.Option(None, "--seeds", help="Seeds per cell (default: the preset's)."),
        init: Path = typer.Option(None, "--init", help="Initial weights (default: pre-train; paper: required)."),
        device: Device = typer.Option(Device.AUTO, "--device", help=f"Where teachers and students run. "
                                      f"{DEVICE_HELP}"),
        as_json: bool = typer.Option(False, "--json", help="Print results.json instead of the table."),
    ) -> None:
        """Run the paper's Table 2: label, train every cell, score the held-out pairs, print the table.

        Resumable: what is already in OUT (labels, finished cells) is reused.
        """
        import json

        from rich.console import Console

        from distill.reproduce import Table2Request, reproduce_table2

        if seeds is not None and seeds < 1:
            from manifests.errors import ConfigError

            raise ConfigError(f"--seeds must be >= 1, got {seeds}")
        _check_arguments(out, root, teacher, teacher_weights, init, str(device))
        console = Console(stderr=True)
        req = Table2Request(preset=preset.value, out=out, root=root, teacher=teacher,
                            teacher_weights=teacher_weights, seeds=seeds, init=init, device=resolve_device(device))
        res = reproduce_table2(req, log=lambda s: console.print(s, highlight=False, markup=False))
        if as_json:
            typer.echo(json.dumps({k: v for k, v in res.items() if k != "markdown"}, indent=1, ensure_ascii=False))
        else:
            typer.echo(res["markdown"], nl=False)
            typer.echo(f"results: {out / 'results.json'}  chart: {out / 'table2.png'}  "
                       f"cells skipped (already done): {res['cells_skipped']}/{len(res['cells'])}")
