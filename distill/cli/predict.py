"""``distill predict``: a trained DWARF checkpoint -> KITTI submission PNGs (disp_0/, disp_1/, flow/)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from distill.cli._choices import DEVICE_HELP, Device, Precision, Scale, Split, Variant, resolve_device


def predict(
    checkpoint: Path = typer.Option(..., "--checkpoint", help="A checkpoint written by `distill train` "
                                    "(RUN/stage<i>_<name>.pt), or a shipped student's name (`distill student "
                                    "list`)."),
    root: Path = typer.Option(..., "--root", help="KITTI 2015 root (or a `distill synth` tree)."),
    split: Split = typer.Option(Split.TRAINING, "--split", help="Which split's pairs to predict."),
    out: Path = typer.Option(..., "--out", help="Output folder (disp_0/, disp_1/, flow/ are created)."),
    sequences: str = typer.Option(None, "--sequences", help="Only these sequences, e.g. 160-199 or 0,4,7-9 "
                                  "(default: all)."),
    device: Device = typer.Option(Device.AUTO, "--device", help=f"Where the network runs. {DEVICE_HELP}"),
    precision: Precision = typer.Option(Precision.AUTO, "--precision", help="Arithmetic: auto (bf16 on a CPU with "
                                        "native bf16, avx512_bf16 or AMX; fp32 elsewhere), fp32, or bf16 / fp16 "
                                        "autocast."),
    scale: Scale = typer.Option(Scale.AUTO, "--scale", help="auto: run the student at the image size it was "
                                "trained at (the trained width, the input's aspect) and resize its outputs back "
                                "(disparities and u × the width ratio, v × the height ratio); native: at the "
                                "input's size. A checkpoint that records no size runs native."),
    variant: Variant = typer.Option(None, "--variant", help="Refuse a checkpoint of another variant."),
    as_json: bool = typer.Option(False, "--json", help="Print the summary as JSON."),
) -> None:
    """Predict D1, D2 and flow for a split's pairs and write them as KITTI submission PNGs.

    One <seq>_<tt>.png per pair in disp_0/ (D1), disp_1/ (D2) and flow/, at the input's size, ready for
    `distill eval` or the KITTI server; a progress bar on stderr. A pair whose images are missing or broken
    is named on stderr ("failed: ...") and the command exits 3 after writing the others. A student run at more
    than 2× (or under ½ of) the size it was trained at says so in one "warning: ..." line on stderr.
    """

    import distill.checks as _checks
    from distill.kitti import check_sequences, parse_sequences
    from distill.student.predict import predict_split
    from distill.student.pretrained import resolve_checkpoint

    checkpoint = resolve_checkpoint(checkpoint, "--checkpoint")
    _checks.out_dir(out, "--out")
    _checks.device(str(device))
    seqs = parse_sequences(sequences) if sequences else None
    if seqs is not None:  # before the progress bar: a refusal is one line
        check_sequences(root, str(split), seqs)
    from distill.progress import counter

    with counter("predict", "pairs", quiet=as_json) as update:
        summary = predict_split(
            checkpoint, root, split.value, out, sequences=seqs, device=resolve_device(device),
            precision=precision.value, scale=scale.value, variant=variant.value if variant else None,
            on_progress=lambda done, total, sid: update(done, total),
        )
    if as_json:
        typer.echo(json.dumps(summary.to_dict()))
    else:
        s = summary
        at = f"{s.ran_at[0]}×{s.ran_at[1]}" if s.ran_at else "-"
        typer.echo(f"wrote {s.written} predictions ({s.variant}, {s.device}, {s.precision}, scale {s.scale}: "
                   f"trained at {s.trained_scale or 'an unrecorded size'}, ran at {at}, "
                   f"{s.seconds_per_sample:.3f} s/sample) to {s.out}" +
                   (f"; {len(s.failed)} pairs failed" if s.failed else ""))
    if summary.warning:
        typer.echo(summary.warning, err=True)
    for e in summary.failed:
        typer.echo(f"failed: {e}", err=True)
    if summary.failed:
        from distill.errors import EXIT_FAILED_SAMPLES

        raise typer.Exit(EXIT_FAILED_SAMPLES)


def register(app: typer.Typer) -> None:
    app.command("predict")(predict)
