"""``distill train --schedule gt|px|px+gt|px-then-gt|ft3d ...``: train DWARF on a schedule of manifest selections."""

from __future__ import annotations

from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("train")
    def train_cmd(
        schedule: str = typer.Option(..., "--schedule", help="gt | px | px+gt | px-then-gt | ft3d"),
        out: Path = typer.Option(..., "--out", help="Run folder: state.pt, run.json, tb/, per-stage weights."),
        root: Path = typer.Option(None, "--root", help="KITTI root (images, validation GT)."),
        labels: Path = typer.Option(None, "--labels", help="Proxy LABELS folder (distill generate)."),
        gt_labels: Path = typer.Option(None, "--gt-labels", help="GT LABELS folder (generate --teacher gt)."),
        ft3d: Path = typer.Option(None, "--ft3d", help="FlyingThings3D subset root (schedule ft3d)."),
        variant: str = typer.Option("full", "--variant", help="full | dense-3dcorr | dense | baseline | tiny"),
        preset: str = typer.Option("ablation", "--preset", help="ablation | paper | smoke"),
        config: Path = typer.Option(None, "--config", help="TOML: [train] schedule knobs, [loop] loop knobs."),
        init: Path = typer.Option(None, "--init", help="Start from these weights (students.checkpoint)."),
        resume: bool = typer.Option(False, "--resume", help="Continue the run in --out exactly where it stopped."),
        dry_run: bool = typer.Option(False, "--dry-run", help="Print stages, samples, steps, learning rates; exit."),
        device: str = typer.Option("cpu", "--device", help="cpu | cuda"),
        seed: int = typer.Option(0, "--seed"),
        train_sequences: str = typer.Option(None, "--train-sequences", help="e.g. 0-159 (default: all but val)."),
        val_sequences: str = typer.Option(None, "--val-sequences", help="e.g. 160-199 (default: see docs)."),
        images: str = typer.Option("auto", "--images",
                                   help="auto (shard images where stored, else PNGs) | kitti (PNGs) | shard."),
        workers: int = typer.Option(2, "--workers", help="DataLoader workers."),
        as_json: bool = typer.Option(False, "--json", help="--dry-run: print JSON."),
    ) -> None:
        """Train the DWARF student; progress on stderr, the final summary (JSON) on stdout."""
        import json

        from distill.kitti import parse_sequences
        from distill.train import TrainRequest, describe, make_plan

        req = TrainRequest(
            schedule=schedule, out=out, root=root, labels=labels, gt_labels=gt_labels, ft3d=ft3d, variant=variant,
            preset=preset, config=config, init=init, resume=resume, device=device, seed=seed,
            train_sequences=parse_sequences(train_sequences) if train_sequences else None,
            val_sequences=parse_sequences(val_sequences) if val_sequences else None, images=images, workers=workers)
        plan = make_plan(req)
        info = describe(plan)
        if dry_run:
            if as_json:
                typer.echo(json.dumps(info, indent=1))
                return
            typer.echo(f"schedule {info['schedule']} (preset {info['preset']}, variant {info['variant']})")
            typer.echo(f"train sequences {info['train_sequences']}; {info['validation']}")
            for i, st in enumerate(info["stages"]):
                lrs = ", ".join(f"{lr:.3g} from step {s}" for s, lr in st["lr"])
                typer.echo(f"stage {i} {st['name']}: {st['samples']} samples ({st['of_which_gt']} GT) of "
                           f"{st['labels']}/{st['split']}, {st['steps']} steps, batch {st['batch']}, "
                           f"crop {st['crop'][0]}x{st['crop'][1]}, loss {st['loss']}, lr {lrs}")
            return
        from rich.console import Console

        from distill.train_run import run

        console = Console(stderr=True)
        result = run(plan, log=lambda s: console.print(s, highlight=False, markup=False))
        typer.echo(json.dumps({"out": str(out), **result}))
