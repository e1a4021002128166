"""``distill reproduce table2``: the paper's Table 2 (Gt, Px, Px+Gt, Px→Gt) plus a masked row and label quality."""

from __future__ import annotations

from pathlib import Path

import typer

from distill.cli._choices import DEVICE_HELP, Device, resolve_device
from distill.recipes import preset_names, shipped


def _check_arguments(out: Path, root: Path | None, teacher: str | None, weights: Path | None, init: Path | None,
                     device: str) -> Path | None:
    """Refuse what the run could not honour before it synthesises or labels anything (minutes of work); returns
    the file ``--init`` names (a checkpoint's path or a shipped student's name), None without it."""
    import distill.checks as _checks
    from distill.labels.errors import DataError
    from distill.teachers.registry import check_labels, check_options

    _checks.out_dir(out, "--out")
    _checks.device(device)
    if root is not None:
        _checks.in_dir(root, "--root")
    if init is not None:
        from distill.student.pretrained import resolve_checkpoint

        init = resolve_checkpoint(init, "--init")
    if weights is not None and not weights.exists():
        raise DataError(weights, "does not exist (--teacher-weights)")
    if teacher is not None:
        check_labels(teacher)
        check_options(teacher, {"weights": str(weights)} if weights else {}, "--teacher-weights")
    return init


def _check_numbers(seeds: int | None, threads: int, seeds_key: str = "seeds", counts: tuple | None = None) -> None:
    """--seeds, --threads (and --gt-counts) held to the ranges of the recipe fields they stand for."""
    from distill.checks import check_field
    from distill.reproduce.presets import ReproPreset, StudentRecipe

    check_field(ReproPreset, seeds_key, seeds, "--seeds")
    check_field(StudentRecipe, "threads", threads, "--threads")
    check_field(ReproPreset, "scarcity_counts", counts, "--gt-counts")


def _set_threads(threads: int) -> None:
    if threads:
        import torch

        torch.set_num_threads(threads)


PRESET_HELP = (f"A shipped recipe ({' | '.join(preset_names())}: smoke checks that it runs in about a minute, cpu "
               "is the paper's ablation scaled to a 2-core machine, paper is real KITTI on a GPU) or a recipe file "
               "(.toml, e.g. experiments/tables/<name>.toml).")


def _recipe(preset: str, sets: list[str], print_config: bool):
    """The resolved recipe; None after printing it (--print-config)."""
    from distill import tomlconf
    from distill.reproduce.presets import resolve_preset

    recipe = resolve_preset(preset, tuple(sets))
    if print_config:
        typer.echo(tomlconf.dumps(recipe), nl=False)
        return None
    return recipe


# the options table2 and gt-scarcity share (one definition each)
PRESET = typer.Option("smoke", "--preset", help=PRESET_HELP)
SETS = typer.Option([], "--set", help="KEY=VALUE over the recipe, e.g. seeds=6 or train.steps=600 (repeatable; "
                    "the keys --print-config shows).")
PRINT_CONFIG = typer.Option(False, "--print-config", help="Print the resolved recipe as TOML and exit (--preset "
                            "takes the file back).")


def table2(
    out: Path = typer.Option(..., "--out", help="Output folder (resumable: finished cells are skipped)."),
    preset: str = PRESET,
    sets: list[str] = SETS,
    print_config: bool = PRINT_CONFIG,
    root: Path = typer.Option(None, "--root", help="KITTI root; omitted (smoke, cpu): a synthetic tree in OUT."),
    teacher: str = typer.Option(None, "--teacher", help="Proxy teacher (registry name or module:Class)."),
    teacher_weights: Path = typer.Option(None, "--teacher-weights", help="Weights file for a netdef teacher "
                                         "(`distill teachers import`)."),
    seeds: int = typer.Option(None, "--seeds", help="Seeds per cell (default: the preset's)."),
    init: Path = typer.Option(None, "--init", help="Initial weights, a checkpoint or a shipped "
                            "student's name (default: pre-train; paper: required)."),
    device: Device = typer.Option(Device.AUTO, "--device", help=f"Where teachers and students run. "
                                  f"{DEVICE_HELP}"),
    as_json: bool = typer.Option(False, "--json", help="Print results.json instead of the table."),
    threads: int = typer.Option(0, "--threads", help="Torch threads of this process (0: every core). Two "
                                "processes on one --out share its cells (each cell is locked while it runs): "
                                "on a 2-core machine give each --threads 1."),
) -> None:
    """Run the paper's Table 2: label, train every cell, score the held-out pairs, print the table.

    Resumable: what is already in OUT (labels, finished cells) is reused.
    """
    import json

    from rich.console import Console

    from distill.reproduce import Table2Request, reproduce_table2

    recipe = _recipe(preset, sets, print_config)
    if recipe is None:
        return
    _check_numbers(seeds, threads)
    init = _check_arguments(out, root, teacher, teacher_weights, init, str(device))
    _set_threads(threads)
    console = Console(stderr=True)
    req = Table2Request(preset=recipe, out=out, root=root, teacher=teacher,
                        teacher_weights=teacher_weights, seeds=seeds, init=init, device=resolve_device(device))
    from distill.progress import counter

    with counter("table2", "cells", quiet=as_json) as update:
        res = reproduce_table2(req, log=lambda s: console.print(s, highlight=False, markup=False),
                               on_progress=update)
    if as_json:
        typer.echo(json.dumps({k: v for k, v in res.items() if k != "markdown"}, indent=1, ensure_ascii=False))
    else:
        typer.echo(res["markdown"], nl=False)
        typer.echo(f"results: {out / 'results.json'}  chart: {out / 'table2.png'}  "
                   f"cells skipped (already done): {res['cells_skipped']}/{len(res['cells'])}")


def pretrain_cmd(
    out: Path = typer.Option(..., "--out", help="Output folder (resumable): tree/, pretrain/ and the weights."),
    student: str = typer.Option("tiny-synth320-match", "--student", help="Which shipped student to rebuild: "
                                f"{', '.join(shipped('students'))}."),
    device: Device = typer.Option(Device.AUTO, "--device", help=f"Where the student trains. {DEVICE_HELP}"),
) -> None:
    """Rebuild a pre-trained student the repository ships, with the exact recipe behind it.

    Writes OUT/<student>.pt (float16 weights) and OUT/<student>.json (sha256, held-out rates, learning curve).
    """
    from rich.console import Console

    import distill.checks as _checks
    from distill.reproduce.prepare import pretrain_student
    from distill.reproduce.presets import student_recipe

    recipe = student_recipe(student)
    _checks.out_dir(out, "--out")
    console = Console(stderr=True)
    rec = pretrain_student(recipe, out, resolve_device(device),
                           log=lambda s: console.print(s, highlight=False, markup=False))
    typer.echo(f"{out / rec['file']}  sha256 {rec['sha256']}  held-out " + ", ".join(
        f"{k} {v:.2f} %" for k, v in rec["heldout"].items() if k.endswith("-all")))


def gt_scarcity(
    out: Path = typer.Option(..., "--out", help="Output folder, shared with `reproduce table2` of the same "
                             "preset (its tree, labels and initial student are reused; resumable)."),
    preset: str = PRESET,
    sets: list[str] = SETS,
    print_config: bool = PRINT_CONFIG,
    gt_counts: str = typer.Option(None, "--gt-counts", help="Comma-separated numbers of GT sequences "
                                     "(default: the preset's; cpu: 8,32,160)."),
    root: Path = typer.Option(None, "--root", help="KITTI root; omitted (smoke, cpu): a synthetic tree in OUT."),
    seeds: int = typer.Option(None, "--seeds", help="Seeds per point (default: the preset's; cpu: 2)."),
    init: Path = typer.Option(None, "--init", help="Initial weights, a checkpoint or a shipped "
                            "student's name (default: the preset's)."),
    device: Device = typer.Option(Device.AUTO, "--device", help=f"Where teachers and students run. {DEVICE_HELP}"),
    threads: int = typer.Option(0, "--threads", help="Torch threads of this process (0: every core). Two "
                                "processes on one --out share its cells (each cell is locked while it runs): "
                                "on a 2-core machine give each --threads 1."),
    as_json: bool = typer.Option(False, "--json", help="Print scarcity.json instead of the table."),
) -> None:
    """How much GT before proxies stop helping: Gt against Px→Gt for several numbers of GT sequences.

    Writes OUT/scarcity.json and OUT/scarcity.png (held-out F1-all and D1-all against the number of GT sequences).
    """
    import json

    from rich.console import Console

    from distill.labels.errors import ConfigError
    from distill.reproduce import Table2Request
    from distill.reproduce.scarcity import reproduce_gt_scarcity

    recipe = _recipe(preset, sets, print_config)
    if recipe is None:
        return
    try:
        counts = tuple(int(x) for x in gt_counts.split(",")) if gt_counts else None
    except ValueError as e:
        raise ConfigError(f"--gt-counts must be comma-separated integers, got {gt_counts!r}") from e
    _check_numbers(seeds, threads, "scarcity_seeds", counts)
    init = _check_arguments(out, root, None, None, init, str(device))
    _set_threads(threads)
    console = Console(stderr=True)
    req = Table2Request(preset=recipe, out=out, root=root, seeds=seeds, init=init,
                        device=resolve_device(device))
    from distill.progress import counter

    with counter("gt-scarcity", "cells", quiet=as_json) as update:
        res = reproduce_gt_scarcity(req, counts, log=lambda s: console.print(s, highlight=False, markup=False),
                                    on_progress=update)
    if as_json:
        typer.echo(json.dumps(res, indent=1, ensure_ascii=False))
        return
    typer.echo("| row | GT sequences | F1-All | D1-All | seeds |")
    typer.echo("|---|---:|---:|---:|---|")
    for p in res["points"]:
        f1, d1 = p["stats"]["F1-All"], p["stats"]["D1-All"]
        typer.echo(f"| {p['label']} | {p['gt_count']} | {f1['mean']:.2f} ({f1['min']:.2f}-{f1['max']:.2f}) | "
                   f"{d1['mean']:.2f} ({d1['min']:.2f}-{d1['max']:.2f}) | {len(f1['seeds'])} |")
    typer.echo(f"results: {out / 'scarcity.json'}  plot: {out / 'scarcity.png'}")


def register(app: typer.Typer) -> None:
    group = typer.Typer(help="Reproduce the paper's experiments.", no_args_is_help=True)
    app.add_typer(group, name="reproduce")
    group.command("table2")(table2)
    group.command("pretrain")(pretrain_cmd)
    group.command("gt-scarcity")(gt_scarcity)
