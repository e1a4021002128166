"""``distill show``: a PNG of one sample: its images, then per quantity (D1, D2, flow) the GT, the estimate and the
devkit's error image, with colour bars in px and the pair's devkit metrics in the title."""

from __future__ import annotations

from pathlib import Path

import typer


def _refuse_contradictions(root, gt, seq, pred, labels, sample_id) -> None:
    from distill.errors import ConfigError

    if root is not None and gt is not None:
        raise ConfigError("--root and --gt both name the GT: give one of them")
    if labels is not None:
        if pred is not None or seq is not None:
            raise ConfigError("--labels shows a label set's sample (--id), not predictions: drop --pred / --seq")
        if sample_id is None:
            raise ConfigError("--labels needs --id SAMPLE_ID")
        return
    if sample_id is not None:
        raise ConfigError("--id names a sample of --labels LABELS: give --labels, or --seq with --gt/--root/--pred")
    if seq is None or (root is None and gt is None and pred is None):
        raise ConfigError("give --labels LABELS --id ID, or --seq N with --gt GT_FOLDER / --root KITTI and/or --pred")


def show(
    out: Path = typer.Option(..., "--out", help="PNG file to write."),
    root: Path = typer.Option(None, "--root", help="KITTI root (or a `distill synth` tree): its training split "
                              "is the GT and holds the images. Or --gt."),
    gt: Path = typer.Option(None, "--gt", help="A GT folder itself: data_scene_flow/training (image_2/, "
                            "disp_occ_0/, ...)."),
    seq: int = typer.Option(None, "--seq", min=0, help="Sequence id (pair 10 -> 11), with --gt/--root and/or --pred."),
    pred: Path = typer.Option(None, "--pred", help="Predictions in the submission layout (disp_0/, disp_1/, flow/)."),
    labels: Path = typer.Option(None, "--labels", help="A LABELS folder (distill generate): its proxies are the "
                                "estimate, against --gt/--root or else the GT of the tree they were labelled from."),
    sample_id: str = typer.Option(None, "--id", help="The sample of --labels to show (kitti15/<split>/<seq>_<t>)."),
) -> None:
    """Draw one sample: for D1, D2 and Fl the GT, the estimate and the devkit's error image (one row each), flow in
    the Middlebury wheel, disparity in the devkit's colours, errors in the devkit's log colours, colour bars in px.
    Either --seq N with --gt/--root and/or --pred, or --labels LABELS --id ID (with --gt/--root optionally)."""
    import sys

    import distill.checks as _checks
    from distill.cli._gt import gt_folder
    from distill.errors import ConfigError
    from distill.viz.figure import save_png
    from distill.viz.sample import sample_from_files, sample_from_labels
    from distill.viz.sample_figure import metrics_line, sample_figure

    _refuse_contradictions(root, gt, seq, pred, labels, sample_id)
    _checks.out_file(out, "--out")
    gt_dir = gt_folder(root, gt) if (root, gt) != (None, None) else None
    if labels is not None:
        _checks.labels_dir(labels, "--labels")
        try:
            sample = sample_from_labels(labels, sample_id, gt_dir, root)
        except KeyError as e:
            raise ConfigError(str(e).strip("'\"")) from e
    else:
        if pred is not None:
            _checks.in_dir(pred, "--pred")
        sample = sample_from_files(gt_dir, seq, pred)
    drawn = sample_figure(sample)
    save_png(drawn.fig, out, description=drawn.title)
    for note in sample.notes:
        print(f"note: {note}", file=sys.stderr)
    print(f"wrote {out}: {metrics_line(sample.metrics)}", file=sys.stderr)


def register(app: typer.Typer) -> None:
    app.command("show")(show)
