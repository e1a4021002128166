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
    """What ``predict_split`` wrote: count, output folder, variant, timing (s per sample, model only), and the
    pairs it could not predict (``"<sample id>: <why>"``, empty when none failed)."""

    written: int
    out: Path
    variant: str
    device: str
    precision: str
    seconds_per_sample: float
    failed: tuple[str, ...] = ()

    def to_dict(self) -> dict:
        return {**self.__dict__, "out": str(self.out)}


def _check_options(device: str, precision: str) -> None:
    import torch

    from distill.student.inference import inference_precision

    inference_precision(precision)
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
    variant: str | None = None,
    on_progress: Callable[[int, int, str], None] | None = None,
) -> PredictSummary:
    """Predict every usable sample of ``split`` under ``root`` and write KITTI submission PNGs into ``out``.

    Raises DataError (missing / corrupt checkpoint, bad root, a split without pairs), ConfigError (wrong variant,
    bad device or precision, unknown split). A pair whose images are missing or unreadable is recorded in
    ``failed`` and the others go on. ``on_progress(done, total, sample_id)`` is called after each sample.
    """
    import torch

    from distill.kitti import list_samples, past_the_end
    from distill.student.checkpoint import load_checkpoint
    from distill.student.inference import autocast, inference_precision
    from distill.student.pretrained import resolve_checkpoint

    _check_options(device, precision)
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
    for i, s in enumerate(samples):
        try:  # only the four images matter here (discovery's problems may be about GT, which predict ignores)
            imgs = _load_images(s)
        except DataError as e:
            failed.append(f"{s.sample_id}: {e}")
            if on_progress is not None:
                on_progress(i + 1, len(samples), s.sample_id)
            continue
        x = [torch.from_numpy(im).permute(2, 0, 1)[None].float().div_(255).to(device) for im in imgs]
        t0 = time.perf_counter()
        with torch.inference_mode(), autocast(device, precision):
            pred = model.predict(*x)
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        model_s += time.perf_counter() - t0
        arrs = {
            "d1": pred["d1"][0, 0].float().cpu().numpy(),
            "d2": pred["d2"][0, 0].float().cpu().numpy(),
            "flow": pred["flow"][0].float().permute(1, 2, 0).cpu().numpy(),
        }
        write_prediction(out, f"{s.seq:06d}_{s.t:02d}.png", arrs)
        if on_progress is not None:
            on_progress(i + 1, len(samples), s.sample_id)
    written = len(samples) - len(failed)
    return PredictSummary(written, out, meta["variant"], device, inference_precision(precision),
                          model_s / max(written, 1), tuple(failed))
