"""``distill train --schedule gt|px|px+gt|px-then-gt|ft3d ...``: train DWARF on a schedule of manifest selections."""

from __future__ import annotations

from pathlib import Path

import typer

from distill.cli._choices import (
    DEVICE_HELP,
    Device,
    Images,
    Precision,
    Schedule,
    TrainPreset,
    Variant,
    resolve_device,
)
from distill.labels.errors import ConfigError


def train_cmd(
    schedule: Schedule = typer.Option(None, "--schedule", help="What the student learns from: gt (KITTI GT), px "
                                      "(proxy labels), px+gt (both mixed), px-then-gt (proxies, then GT "
                                      "fine-tuning), ft3d (FlyingThings3D pre-training). Required unless --config "
                                      "gives [run] schedule."),
    out: Path = typer.Option(..., "--out", help="Run folder to write: config.toml, state.pt, tb/, per-stage "
                     "weights."),
    root: Path = typer.Option(None, "--root", help="KITTI root: the images and the validation GT."),
    labels: Path = typer.Option(None, "--labels", help="Proxy LABELS folder (`distill generate`)."),
    gt_labels: Path = typer.Option(None, "--gt-labels", help="GT LABELS folder (`distill generate --teacher gt`)."),
    ft3d: Path = typer.Option(None, "--ft3d", help="FlyingThings3D subset root (schedule ft3d)."),
    variant: Variant = typer.Option(None, "--variant", help="DWARF variant (`distill student info`; "
                                    "default: the recipe's, full under --preset)."),
    preset: TrainPreset = typer.Option(None, "--preset", help="Steps, batch, crop and learning rates: ablation "
                                       "(Table 2: 50k steps), paper (the submission: 50k + 5k), smoke (a few "
                                       "steps, a check that it runs). With neither --preset nor --config: "
                                       "the shipped recipe quick (tiny student, 240 + 60 steps at 320x128: "
                                       "minutes on a CPU; --print-config shows it)."),
    config: Path = typer.Option(None, "--config", help="TOML file (a run's RUN/config.toml, or a part of one): "
                                "[run] any of the options above and below by name; [train] steps, gt_steps, "
                                "batch, crop, pad_to, lr0, stage2_lr, proxy_valid_with, proxy_weight, color_p, "
                                "zoom_p, ema, ema_warmup over the preset; [loop] seed, workers, ckpt_every, val_every, "
                                "stage_val_points, log_every, stop_at, precision. "
                                "Options given on the command line win."),
    sets: list[str] = typer.Option([], "--set", help="SECTION.KEY=VALUE over the config, e.g. train.lr0=1e-4 or "
                                   "run.schedule=gt (repeatable; the keys of --config)."),
    print_config: bool = typer.Option(False, "--print-config", help="Print the resolved config as TOML (what "
                                      "RUN/config.toml will hold; --config takes it back) and exit."),
    init: Path = typer.Option(None, "--init", help="Start from these weights: a checkpoint "
                            "(distill.student.checkpoint) or a shipped student's name (`distill student list`)."),
    resume: bool = typer.Option(False, "--resume", help="Continue the run in --out exactly where it stopped."),
    dry_run: bool = typer.Option(False, "--dry-run", help="Print stages, samples, steps, learning rates; exit."),
    device: Device = typer.Option(Device.AUTO, "--device", help=f"Where to train. {DEVICE_HELP}"),
    seed: int = typer.Option(None, "--seed", help="Random seed (weights, sampling, augmentation; default 0)."),
    train_sequences: str = typer.Option(None, "--train-sequences", help="Sequences to train on, e.g. 0-159 "
                                        "(default: all but the validation ones)."),
    val_sequences: str = typer.Option(None, "--val-sequences", help="Sequences to validate on, e.g. "
                                      "160-199 (default: 160-199 when the tree has them, else its last fifth)."),
    images: Images = typer.Option(Images.AUTO, "--images", help="Where input images come from: auto (from "
                                  "the shards where stored, else the PNGs), kitti (the PNGs), shard (the "
                                  "shards only)."),
    workers: int = typer.Option(2, "--workers", help="DataLoader worker processes."),
    precision: Precision = typer.Option(None, "--precision", help="The forward's arithmetic: auto (the "
                                        "default: bf16 autocast on a CPU with native bf16, avx512_bf16 or AMX; "
                                        "fp32 elsewhere), fp32 "
                                        "or bf16 (fp16 is for inference: training it needs loss scaling). Weights, "
                                        "Adam and the loss stay fp32; validation runs in fp32."),
    as_json: bool = typer.Option(False, "--json", help="With --dry-run: print the plan as JSON."),
) -> None:
    """Train the DWARF student on labels and validate it on held-out sequences.

    Writes the run folder (exact resume with --resume); progress goes to stderr, the final summary (JSON)
    to stdout.
    """
    import json

    from distill.kitti import parse_sequences
    from distill.training.config_file import config_text, read_config
    from distill.training.image_tree import check_image_tree
    from distill.training.plan import TrainRequest, describe, make_plan

    given = {"schedule": schedule and schedule.value, "root": root, "labels": labels, "gt_labels": gt_labels,
             "ft3d": ft3d, "variant": variant and variant.value, "preset": preset and preset.value,
             "init": init, "seed": seed,
             "train_sequences": parse_sequences(train_sequences) if train_sequences else None,
             "val_sequences": parse_sequences(val_sequences) if val_sequences else None}
    if config is None and preset is None:  # no recipe given: the one that finishes on a laptop CPU in minutes
        from distill.recipes import shipped

        config = shipped("train")["quick"]
    fields = {**read_config(config, tuple(sets)),
              **{k: v for k, v in given.items() if v is not None}}
    if "schedule" not in fields:
        raise ConfigError("--schedule is required (or [run] schedule in the --config file)")
    if precision is Precision.FP16:
        raise ConfigError("--precision fp16: training runs in auto, fp32 or bf16 (fp16 would need loss scaling)")
    if precision is not None:  # over [loop] precision of the config, as every option given
        fields["loop"] = {**fields.get("loop", {}), "precision": precision.value}
    req = TrainRequest(**fields, out=out, resume=resume, device=resolve_device(device), images=images.value,
                       workers=workers)
    plan = make_plan(req)
    check_image_tree(plan)
    if print_config:
        typer.echo(config_text(plan), nl=False)
        return
    info = describe(plan)
    if dry_run:
        if as_json:
            typer.echo(json.dumps(info, indent=1))
            return
        typer.echo(f"schedule {info['schedule']} (preset {info['preset']}, variant {info['variant']})")
        typer.echo(f"train sequences {info['train_sequences']}; {info['validation']}; {info['precision_note']}")
        for line in info["skipped"]:
            typer.echo(line)
        for i, st in enumerate(info["stages"]):
            lrs = ", ".join(f"{lr:.3g} from step {s}" for s, lr in st["lr"])
            typer.echo(f"stage {i} {st['name']}: {st['samples']} samples ({st['of_which_gt']} GT) of "
                       f"{st['labels']}/{st['split']}, {st['steps']} steps, batch {st['batch']}, "
                       f"crop {st['crop'][0]}x{st['crop'][1]}, loss {st['loss']}, lr {lrs}"
                       + (f", weights averaged (ema {st['ema']:g})" if st["ema"] else ""))
        return
    from rich.console import Console

    from distill.progress import counter
    from distill.training.run import run

    console = Console(stderr=True)
    with counter("train", "steps") as update:
        result = run(plan, log=lambda s: console.print(s, highlight=False, markup=False), on_progress=update)
    typer.echo(json.dumps({"out": str(out), **result}))


def register(app: typer.Typer) -> None:
    app.command("train")(train_cmd)
