"""``distill show``: a PNG panel of one sample (images, flow, disparities, devkit error maps)."""

from __future__ import annotations

from pathlib import Path

import typer


def show(
    out: Path = typer.Option(..., "--out", help="PNG file to write."),
    gt: Path = typer.Option(None, "--gt", help="KITTI GT folder (data_scene_flow/training): images and GT."),
    seq: int = typer.Option(None, "--seq", min=0, help="Sequence id (pair 10 -> 11) with --gt / --pred."),
    pred: Path = typer.Option(None, "--pred", help="Predictions in the submission layout (disp_0/, ...)."),
    labels: Path = typer.Option(None, "--labels", help="A LABELS folder (distill generate) ..."),
    sample_id: str = typer.Option(None, "--id", help="... and the sample id to show from it."),
    cols: int = typer.Option(2, "--cols", min=1, help="Tiles per row."),
) -> None:
    """Draw a sample: flow in the Middlebury wheel, disparity in the devkit's colours, D1/D2/Fl errors in
    the devkit's log colours. Either --gt/--pred with --seq, or --labels with --id."""
    import sys

    import distill.checks as _checks
    from distill.errors import ConfigError
    from distill.labels.kitti_png import write_image
    from distill.viz.colors import panel
    from distill.viz.panels import tiles_from_files, tiles_from_labels

    _checks.out_file(out, "--out")
    for arg, folder in (("--gt", gt), ("--pred", pred)):
        if folder is not None:
            _checks.in_dir(folder, arg)
    if labels is not None:
        _checks.labels_dir(labels, "--labels")
        if sample_id is None:
            raise ConfigError("--labels needs --id SAMPLE_ID")
        try:
            tiles = tiles_from_labels(labels, sample_id)
        except KeyError as e:
            raise ConfigError(str(e).strip("'\"")) from e
    else:
        if seq is None or (gt is None and pred is None):
            raise ConfigError("give --gt and/or --pred with --seq, or --labels with --id")
        tiles = tiles_from_files(gt, seq, pred)
    out.parent.mkdir(parents=True, exist_ok=True)
    write_image(out, panel(tiles, cols=cols))
    print(f"wrote {out} ({len(tiles)} tiles: {', '.join(t for t, _ in tiles)})", file=sys.stderr)


def register(app: typer.Typer) -> None:
    app.command("show")(show)
