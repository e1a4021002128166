"""``distill synth OUT``: write a synthetic KITTI tree with exact ground truth (distill.synth)."""

from __future__ import annotations

import json
from pathlib import Path

import typer

from distill.cli._choices import SynthPreset

# SynthConfig's fields as this command's options spell them (their ranges are the fields')
OPTIONS = {"sequences": "--num-sequences", "width": "--width", "height": "--height", "seed": "--seed",
           "frames": "--frames", "noise_sigma": "--noise", "illumination": "--illumination"}


def synth(
    out: Path = typer.Argument(..., help="Output root (becomes a KITTI root for --root)."),
    preset: SynthPreset = typer.Option(SynthPreset.KITTI, "--preset", help="Defaults to start from: kitti "
                                       "(4 × 1242×375), demo (4 × 320×128), test (3 × 320×96). Options "
                                       "below override them."),
    sequences: int = typer.Option(None, "--num-sequences", help="Number of sequences (000000 … N−1)."),
    width: int = typer.Option(None, "--width", help="Image width in px (the rig scales with it)."),
    height: int = typer.Option(None, "--height", help="Image height in px."),
    seed: int = typer.Option(0, "--seed", help="Random seed: the same seed gives the same tree."),
    frames: int = typer.Option(21, "--frames", help="Multiview frames per sequence (KITTI: 21)."),
    noise: float = typer.Option(None, "--noise", help="Sensor noise std in 8-bit DN (preset: 2)."),
    illumination: float = typer.Option(None, "--illumination", help="Exposure change amplitude (preset: 0.06)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Write into a non-empty OUT."),
    as_json: bool = typer.Option(False, "--json", help="Print the tree's SYNTH.json on stdout."),
) -> None:
    """Write a synthetic KITTI tree with exact ground truth, to try every command without downloads.

    Renders sequences of 3D street scenes in the KITTI layout: images, calib, every GT folder for the
    10→11 pair, and dense GT of all pairs in synthetic_gt_multiview/.
    """
    import dataclasses
    import time

    from distill.checks import check_fields, out_dir
    from distill.errors import ConfigError
    from distill.synth import PRESETS, SynthConfig, generate_tree, pending_config, read_meta

    over = {"sequences": sequences, "width": width, "height": height, "seed": seed, "frames": frames,
            "noise_sigma": noise, "illumination": illumination}
    over = {k: v for k, v in over.items() if v is not None}
    check_fields(SynthConfig, over, OPTIONS)
    cfg = dataclasses.replace(PRESETS[preset.value], **over)
    out_dir(out, "OUT")
    meta = read_meta(out) if out.is_dir() else None
    if meta is not None and meta.get("config") == dataclasses.asdict(cfg):
        typer.echo(f"{out}: already complete for this configuration (nothing to do)", err=True)
    else:
        resumed = out.is_dir() and pending_config(out) == dataclasses.asdict(cfg)  # stopped part-way
        if out.is_dir() and any(out.iterdir()) and not overwrite and not resumed:
            raise ConfigError(f"{out}: not empty (written with another configuration?); pass --overwrite")
        t0 = time.perf_counter()

        def progress(i: int, n: int) -> None:
            typer.echo(f"synth: sequence {i}/{n} done ({time.perf_counter() - t0:.1f} s)", err=True)

        generate_tree(out, cfg, progress=progress)
        typer.echo(f"wrote {cfg.sequences} sequence(s) of {cfg.frames} frames at {cfg.width}x{cfg.height} "
                   f"to {out} in {time.perf_counter() - t0:.1f} s", err=True)
    meta = read_meta(out)
    typer.echo(json.dumps(meta, indent=2) if as_json else str(out))


def register(app: typer.Typer) -> None:
    app.command("synth")(synth)
