"""Run a trained DWARF over a KITTI split and write submission PNGs (disp_0/, disp_1/, flow/) that
``distill eval`` and the KITTI server read.

Files are named ``<seq:06d>_<t:02d>.png`` after the first frame of the pair: ``<seq>_10.png`` for the
training / testing splits, ``<seq>_<tt>.png`` for the multiview splits. Disparities are clipped at 0 and a
pixel below 1/256 px is written as 0 (invalid, the devkit interpolates it), as the official writer does; flow is
valid everywhere.

A pair that cannot be predicted (a missing, truncated or unreadable image, images of different sizes) is not
skipped in silence: the others are still written, and the summary names each failed pair (``distill predict``
then exits 3). Pairs past the last frame of a short multiview sequence are not pairs (``distill splits``).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from distill.labels.errors import ConfigError, DataError

OUT_FOLDERS = ("disp_0", "disp_1", "flow")


@dataclass(frozen=True)
class PredictSummary:
    """What ``predict_split`` wrote: count, output folder, variant, timing (s per sample: the network and the
    resampling of ``scale="auto"``), the pairs it could not predict (``"<sample id>: <why>"``, empty when none
    failed), the scale asked for ("auto" / "native"), the student's trained scale ("W×H" px, None when its
    checkpoint records none), the largest size (W, H) px the network ran at, and ``warning``: one line when
    that size is far from the trained scale (distill.student.scale.far_from_scale), else None."""

    written: int
    out: Path
    variant: str
    device: str
    precision: str
    seconds_per_sample: float
    failed: tuple[str, ...] = ()
    scale: str = "auto"
    trained_scale: str | None = None
    ran_at: tuple[int, int] | None = None
    warning: str | None = None

    def to_dict(self) -> dict:
        return {**self.__dict__, "out": str(self.out), "ran_at": list(self.ran_at) if self.ran_at else None}


def _check_options(device: str, precision: str) -> None:
    import torch

    from distill.student.inference import inference_precision

    inference_precision(precision, device)
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError("--device cuda requested but no CUDA device is available")
    if not (device == "cpu" or device.startswith("cuda")):
        raise ConfigError(f"--device must be cpu or cuda[:N], got {device!r}")


def _load_images(sample) -> list[np.ndarray]:
    from distill.labels.kitti_png import read_image

    imgs = [read_image(p) for p in (sample.l1, sample.r1, sample.l2, sample.r2)]
    shapes = {im.shape for im in imgs}
    if len(shapes) != 1:
        raise DataError(sample.l1, f"the four images of {sample.sample_id} differ in size: {sorted(shapes)}")
    return imgs


def write_prediction(out: Path, name: str, pred: dict) -> None:
    """pred: d1 H×W, d2 H×W, flow H×W×2 (numpy float32, positive px) -> out/{disp_0,disp_1,flow}/name.

    The three folders are created when missing."""
    from distill.labels.kitti_png import write_disp_png, write_flow_png

    out = Path(out)
    for folder in OUT_FOLDERS:
        (out / folder).mkdir(parents=True, exist_ok=True)
    for folder, key in (("disp_0", "d1"), ("disp_1", "d2")):
        d = np.clip(pred[key], 0, None)
        write_disp_png(out / folder / name, d, d * 256.0 >= 1.0)
    write_flow_png(out / "flow" / name, pred["flow"], np.ones(pred["flow"].shape[:2], bool))


def predict_split(
    checkpoint: str | Path,
    root: str | Path,
    split: str,
    out: str | Path,
    *,
    sequences: Sequence[int] | None = None,
    device: str = "cpu",
    precision: str = "auto",
    scale: str = "auto",
    variant: str | None = None,
    on_progress: Callable[[int, int, str], None] | None = None,
) -> PredictSummary:
    """Predict every usable sample of ``split`` under ``root`` and write KITTI submission PNGs into ``out``.

    Raises DataError (missing / corrupt checkpoint, bad root, a split without pairs), ConfigError (wrong variant,
    bad device, precision or scale, unknown split). A pair whose images are missing or unreadable is recorded in
    ``failed`` and the others go on. ``on_progress(done, total, sample_id)`` is called after each sample.
    ``scale``: "auto" runs the student at its trained scale and writes the outputs at the input's size,
    "native" at the input's size (distill.student.inference.predict_pair; distill.student.scale).
    """
    import torch

    from distill.kitti import list_samples, past_the_end
    from distill.student.checkpoint import load_checkpoint
    from distill.student.inference import inference_precision, predict_images
    from distill.student.pretrained import resolve_checkpoint
    from distill.student.scale import check_scale, far_from_scale

    _check_options(device, precision)
    check_scale(scale)
    checkpoint = resolve_checkpoint(checkpoint, "--checkpoint")  # a path, or a shipped student's name
    model, meta = load_checkpoint(checkpoint, variant=variant, map_location=device)
    listed = list_samples(root, split, sequences, usable_only=False)
    past = past_the_end(listed)
    samples = [s for s in listed if s.sample_id not in past]
    if not samples:
        which = f" for sequences {list(sequences)}" if sequences else ""
        raise DataError(Path(root), f"no {split} pairs{which}")
    out = Path(out)
    for folder in OUT_FOLDERS:  # also when no pair can be written: the run's output has its usual layout
        (out / folder).mkdir(parents=True, exist_ok=True)
    model_s = 0.0
    failed: list[str] = []
    ran_at: tuple[int, int] | None = None
    for i, s in enumerate(samples):
        try:  # only the four images matter here (discovery's problems may be about GT, which predict ignores)
            imgs = _load_images(s)
        except DataError as e:
            failed.append(f"{s.sample_id}: {e}")
            if on_progress is not None:
                on_progress(i + 1, len(samples), s.sample_id)
            continue
        t0 = time.perf_counter()
        arrs, size = predict_images(model, imgs, precision=precision, scale=scale)
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        model_s += time.perf_counter() - t0
        ran_at = size if ran_at is None or size[0] * size[1] > ran_at[0] * ran_at[1] else ran_at
        write_prediction(out, f"{s.seq:06d}_{s.t:02d}.png", arrs)
        if on_progress is not None:
            on_progress(i + 1, len(samples), s.sample_id)
    written = len(samples) - len(failed)
    trained = meta.get("scale")
    return PredictSummary(written, out, meta["variant"], device, inference_precision(precision, device),
                          model_s / max(written, 1), tuple(failed), scale, trained.text() if trained else None,
                          ran_at, far_from_scale(trained, ran_at) if ran_at else None)
