"""Predict one pair with a trained DWARF: four RGB images in, D1, D2 and flow in px out."""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch

from distill.labels.errors import ConfigError
from distill.labels.kitti_png import read_image
from distill.labels.shard import IMAGE_KEYS

PRECISIONS = ("auto", "fp32", "bf16", "fp16")  # inference arithmetic (predict_pair, predict_split, distill predict)
ImageLike = str | Path | np.ndarray


def as_image(image: ImageLike, name: str = "image") -> np.ndarray:
    """A path (read as RGB; DataError naming a bad file) or an H×W×3 uint8 RGB array (ValueError otherwise)."""
    if isinstance(image, str | Path):
        return read_image(image)
    arr = np.asarray(image)
    if arr.dtype != np.uint8 or arr.ndim != 3 or arr.shape[2] != 3:
        raise ValueError(f"{name}: expected an H×W×3 uint8 RGB array, got {arr.dtype} of shape {arr.shape}")
    return arr


def to_tensor(image: np.ndarray, device: str | torch.device) -> torch.Tensor:
    """H×W×3 uint8 → 1×3×H×W float32 in [0, 1] on ``device`` (the model's input convention)."""
    return torch.from_numpy(np.ascontiguousarray(image)).permute(2, 0, 1)[None].float().div_(255).to(device)


def inference_precision(precision: str, device: torch.device | str = "cpu", features: list[str] | None = None) -> str:
    """The arithmetic ``precision`` names on ``device``: ``auto`` is bf16 autocast on a CPU with native bf16
    (distill.machine.native_bf16), where it runs the forward faster and, with the encoder kept in fp32
    (distill.student.model.DWARF.forward), moves the outputs by under 1 % relative (docs/speed.md), and fp32
    elsewhere (AVX2-only CPUs, where bf16 is slower; GPUs, not measured). bf16 / fp16 are autocast when asked for.
    ``features``: distill.machine.cpu_features unless given."""
    from distill.machine import native_bf16

    if precision not in PRECISIONS:
        raise ConfigError(f"--precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if precision != "auto":
        return precision
    return "bf16" if _device_type(device) == "cpu" and native_bf16(features) else "fp32"


def _device_type(device: torch.device | str) -> str:
    return device.type if isinstance(device, torch.device) else ("cuda" if str(device).startswith("cuda") else "cpu")


def autocast(device: torch.device | str, precision: str):
    """The autocast context of ``precision`` (auto resolved for ``device``) on ``device``; a null context for fp32."""
    precision = inference_precision(precision, device)
    if precision == "fp32":
        return contextlib.nullcontext()
    dtype = torch.bfloat16 if precision == "bf16" else torch.float16
    return torch.autocast(device_type=_device_type(device), dtype=dtype)


def predict_pair(model: torch.nn.Module, l1: ImageLike, r1: ImageLike, l2: ImageLike, r2: ImageLike, *,
                 precision: str = "fp32", scale: str = "auto") -> dict[str, np.ndarray]:
    """Run ``model`` (a DWARF, e.g. from :func:`distill.student.checkpoint.load_checkpoint`) on one pair.

    Args:
        l1, r1, l2, r2: left/right at t and left/right at t+1, each a file path or an H×W×3 uint8 RGB array;
            all four of one size, any size (``DWARF.predict`` pads to multiples of 64 and crops back).
        precision: "auto" (:func:`inference_precision`: bf16 on a CPU with native bf16, fp32 elsewhere), "fp32",
            or "bf16" / "fp16" autocast.
        scale: "auto" runs the network at the student's trained scale (``model.trained_scale``, set by
            ``load_checkpoint``; distill.student.scale.run_size: the trained width, the input's aspect): the
            images are resized there (AREA when shrinking, bilinear when enlarging), the outputs resized back
            bilinearly, disparities and u × W_in / W_net, v × H_in / H_net (distill.student.resample).
            "native" runs at the input's size; so does "auto" for a model without a recorded scale. A run far
            from the trained scale (distill.student.scale.far_from_scale) warns once (UserWarning).
    Returns:
        d1 H×W and d2 H×W float32 disparities in positive px (d2 at t+1 on the L1 grid), flow H×W×2 float32
        in px (L1 → L2, u right, v down), all at the input's H×W: the arrays
        ``distill.student.predict.write_prediction`` writes as KITTI PNGs.
        The model runs on the device its weights are on, in eval mode.
    """
    import warnings

    from distill.student.scale import far_from_scale

    images = [as_image(im, name) for im, name in zip((l1, r1, l2, r2), IMAGE_KEYS, strict=True)]
    _same_size(images)
    out, size = predict_images(model, images, precision=precision, scale=scale)
    line = far_from_scale(getattr(model, "trained_scale", None), size)
    if line is not None:
        warnings.warn(line, UserWarning, stacklevel=2)
    return out


def predict_images(model: torch.nn.Module, images: Sequence[np.ndarray], *, precision: str = "fp32",
                   scale: str = "auto") -> tuple[dict[str, np.ndarray], tuple[int, int]]:
    """(outputs at the input's size, (W, H) px the network ran at) for four same-sized H×W×3 uint8 images
    (L1, R1, L2, R2); ``precision`` and ``scale`` as in :func:`predict_pair`, without its warning."""
    from distill.student.resample import outputs_to_size, resize_image
    from distill.student.scale import run_size

    h, w = images[0].shape[:2]
    size = run_size(getattr(model, "trained_scale", None), (w, h), scale)
    device = next(model.parameters()).device
    was_training = model.training
    model.eval()
    try:
        with torch.inference_mode(), autocast(device, precision):
            out = model.predict(*(to_tensor(resize_image(im, size), device) for im in images))
    finally:
        model.train(was_training)
    arrs = {
        "d1": out["d1"][0, 0].float().cpu().numpy(),
        "d2": out["d2"][0, 0].float().cpu().numpy(),
        "flow": out["flow"][0].float().permute(1, 2, 0).contiguous().cpu().numpy(),
    }
    return outputs_to_size(arrs, (w, h)), size


def _same_size(images: Sequence[np.ndarray]) -> None:
    shapes = [im.shape for im in images]
    if len(set(shapes)) != 1:
        raise ValueError(f"the four images differ in size: {shapes} (l1, r1, l2, r2)")
