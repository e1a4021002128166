"""``distill predict``: a trained DWARF checkpoint -> KITTI submission PNGs (disp_0/, disp_1/, flow/)."""

from __future__ import annotations

import json
from pathlib import Path

import typer


def register(app: typer.Typer) -> None:
    @app.command("predict")
    def predict(
        checkpoint: Path = typer.Option(..., "--checkpoint", help="a checkpoint written by distill train"),
        root: Path = typer.Option(..., "--root", help="KITTI 2015 root"),
        split: str = typer.Option("training", "--split", help="training | testing | multiview | multiview-testing"),
        out: Path = typer.Option(..., "--out", help="output folder (disp_0/, disp_1/, flow/ are created)"),
        sequences: str = typer.Option(None, "--sequences", help="e.g. 160-199 or 0,4,7-9 (default: all)"),
        device: str = typer.Option("cpu", "--device", help="cpu | cuda"),
        precision: str = typer.Option("fp32", "--precision", help="fp32 | bf16 | fp16 (autocast)"),
        variant: str = typer.Option(None, "--variant", help="refuse a checkpoint of another variant"),
        as_json: bool = typer.Option(False, "--json", help="print the summary as JSON"),
    ) -> None:
        """Reflect-pad to multiples of 64, run, crop, write <seq>_<tt>.png per sample; a progress bar on stderr."""
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        from distill.kitti import parse_sequences
        from distill.predict import predict_split

        seqs = parse_sequences(sequences) if sequences else None
        console = Console(stderr=True)
        columns = (
            TextColumn("predict"), BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
            TextColumn("{task.description}"),
        )
        with Progress(*columns, console=console, transient=False) as bar:
            task = bar.add_task("", total=None)

            def on_progress(done: int, total: int, sid: str) -> None:
                bar.update(task, completed=done, total=total, description=sid)

            summary = predict_split(
                checkpoint, root, split, out, sequences=seqs, device=device, precision=precision,
                variant=variant, on_progress=on_progress,
            )
        if as_json:
            typer.echo(json.dumps(summary.to_dict()))
        else:
            s = summary
            typer.echo(f"wrote {s.written} predictions ({s.variant}, {s.device}, {s.precision}, "
                       f"{s.seconds_per_sample:.3f} s/sample) to {s.out}")
