"""Student checkpoints, one format for resuming and for exports: weights + model config + provenance
(+ optimizer and trainer state when resuming), never arbitrary pickles.

One file written with ``torch.save`` of plain containers (dict / list / tuple / str / int / float / bool / None /
tensors) and read back with ``torch.load(weights_only=True)``: nothing is unpickled but tensors and primitives.
Writes go through ``distill.labels.atomic`` (a temporary name, fsynced, then ``os.replace``d), so a crash
never leaves a half-written checkpoint.

Layout of the saved dict::

    format: "distill-dwarf-checkpoint", version: 1
    variant: str, config: DwarfConfig.to_dict()
    provenance: dict   (schedule, stage, steps, the run's configuration, ...: plain values)
    model: state_dict  optimizer: state_dict | None   trainer_state: dict | None

An export (a stage's weights, a shipped student) has optimizer and trainer_state None; a resume state
(RUN/state.pt, distill.training.loop) fills both. For other tools an export is also written as
``NAME.safetensors`` (the weights) + ``NAME.json`` (format, version, variant, config, provenance), and
:func:`load_checkpoint` reads that pair too.
"""

from __future__ import annotations

import io
import json
import pickle
from pathlib import Path
from typing import Any

import torch

from distill.labels.atomic import write_bytes_atomic, write_text_atomic
from distill.labels.errors import ConfigError, DataError

FORMAT = "distill-dwarf-checkpoint"
VERSION = 1
# Why a torch.load(weights_only=True) refused a file, in place of torch's text (which suggests weights_only=False,
# i.e. running whatever code the pickle holds).
UNPICKLING_REFUSED = ("holds pickled Python objects other than tensors and plain values; refused: distill never "
                      "runs code from a checkpoint (re-save its tensors with torch.save(state_dict) where you "
                      "trust it); it names")


def unpickler_reason(e: BaseException) -> tuple[bool, str]:
    """(refused, reason) of torch.load(weights_only=True)'s UnpicklingError, without torch's advice to load with
    weights_only=False: refused is True for a pickle that names a Python object (a global: code it would run),
    False for bytes that are no pickle at all; reason is the unpickler's own words (e.g. "Unsupported operand
    110", "GLOBAL builtins.print")."""
    text = str(e)
    _, _, after = text.partition("WeightsUnpickler error:")
    reason = next((line.strip() for line in after.splitlines() if line.strip()), text.splitlines()[0][:200])
    if reason.startswith("Unsupported global:"):
        return True, reason.split(" was not", 1)[0].removeprefix("Unsupported global:").strip()
    return False, reason[:200]


_PLAIN = (str, int, float, bool, type(None), torch.Tensor, torch.Size)


def _check_plain(obj: Any, where: str) -> None:
    """Refuse at save time what weights_only loading would refuse later (e.g. numpy arrays, custom objects)."""
    if isinstance(obj, dict):
        for k, v in obj.items():
            if not isinstance(k, str | int | float | bool | tuple):
                raise ConfigError(f"{where}: key {k!r} of type {type(k).__name__} cannot be stored in a checkpoint")
            _check_plain(v, f"{where}[{k!r}]")
    elif isinstance(obj, list | tuple):
        for i, v in enumerate(obj):
            _check_plain(v, f"{where}[{i}]")
    elif not isinstance(obj, _PLAIN):
        raise ConfigError(
            f"{where}: {type(obj).__name__} cannot be stored in a checkpoint (use tensors and plain python values)"
        )


def _config_of(path: Path, model: torch.nn.Module):
    config = getattr(model, "config", None)
    if config is None or not hasattr(config, "to_dict"):
        raise ConfigError(f"{path}: model has no DWARF config; build it with distill.student.build_student")
    return config


def _weights(model: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().cpu().contiguous() for k, v in model.state_dict().items()}


def save_checkpoint(
    path: str | Path,
    model: torch.nn.Module,
    *,
    provenance: dict,
    optimizer: torch.optim.Optimizer | None = None,
    trainer_state: dict | None = None,
) -> Path:
    """Write ``model`` (a DWARF) with its config, provenance and optional optimizer / trainer state to ``path``."""
    path = Path(path)
    config = _config_of(path, model)
    blob = {
        "format": FORMAT,
        "version": VERSION,
        "variant": config.name,
        "config": config.to_dict(),
        "provenance": dict(provenance),
        "model": _weights(model),
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "trainer_state": trainer_state,
    }
    for key in ("config", "provenance", "optimizer", "trainer_state"):
        _check_plain(blob[key], key)
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()  # torch.save to a path reports a failed write without its errno
    torch.save(blob, buf)
    write_bytes_atomic(path, buf.getbuffer())
    return path


def save_safetensors(path: str | Path, model: torch.nn.Module, *, provenance: dict) -> Path:
    """Write ``model``'s weights to ``path`` (``.safetensors``) and its format, variant, config and provenance to
    ``path`` with suffix ``.json``: the export for tools outside torch.load. Returns ``path``."""
    from safetensors.torch import save

    path = Path(path)
    config = _config_of(path, model)
    meta = {"format": FORMAT, "version": VERSION, "variant": config.name, "config": config.to_dict(),
            "provenance": dict(provenance)}
    path.parent.mkdir(parents=True, exist_ok=True)
    # one metadata key: safetensors writes its metadata map in a per-map random order, so two keys would give
    # two identical runs different bytes; the config is the .json beside the file, by name
    write_bytes_atomic(path, save(_weights(model), metadata={"format": FORMAT}))
    write_text_atomic(path.with_suffix(".json"), json.dumps(meta, indent=1))
    return path


def _read_safetensors(path: Path, map_location) -> dict:
    """The checkpoint dict of a ``.safetensors`` + ``.json`` export (optimizer and trainer_state None)."""
    from safetensors.torch import load_file

    meta_path = path.with_suffix(".json")
    if not meta_path.is_file():
        raise DataError(meta_path, f"the config of {path.name} is missing (a safetensors export comes with it)")
    try:
        meta = json.loads(meta_path.read_text())
        weights = load_file(str(path), device=str(map_location))
    except Exception as e:  # safetensors raises its own error types for truncated / foreign files
        raise DataError(path, f"not a readable safetensors export ({type(e).__name__}: {str(e)[:200]})") from e
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        raise DataError(meta_path, f"not a distill DWARF checkpoint config (expected format {FORMAT!r})")
    return {**meta, "model": weights, "optimizer": None, "trainer_state": None}


def read_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict:
    """The raw checkpoint dict (weights_only=True), of a ``.pt`` file or of a ``.safetensors`` + ``.json`` export.
    DataError naming the file for a missing / corrupt / foreign / old file."""
    path = Path(path)
    if not path.is_file():
        raise DataError(path, "checkpoint file is missing")
    if path.suffix == ".safetensors":
        blob = _read_safetensors(path, map_location)
        if blob.get("version") != VERSION:
            raise DataError(path, f"checkpoint version {blob.get('version')!r} is not supported (expected {VERSION})")
        return blob
    try:
        blob = torch.load(path, map_location=map_location, weights_only=True)
    except pickle.UnpicklingError as e:  # torch's own text advises weights_only=False: running the file's code
        refused, reason = unpickler_reason(e)
        raise DataError(path, f"{UNPICKLING_REFUSED}: {reason}" if refused else
                        f"not a readable checkpoint (UnpicklingError: {reason})") from e
    except Exception as e:  # torch raises several types for truncated / foreign files
        raise DataError(path, f"not a readable checkpoint ({type(e).__name__}: {str(e).splitlines()[0][:200]})") from e
    if not isinstance(blob, dict) or blob.get("format") != FORMAT:
        old = isinstance(blob, dict) and {"model", "stage", "step"} <= set(blob)  # the untagged resume state
        raise DataError(path, "a resume state of an older distill without a format tag: start the run again in a new "
                        "--out" if old else f"not a distill DWARF checkpoint (expected format {FORMAT!r})")
    if blob.get("version") != VERSION:
        raise DataError(path, f"checkpoint version {blob.get('version')!r} is not supported (expected {VERSION})")
    return blob


def load_checkpoint(
    path: str | Path, variant: str | None = None, map_location: str | torch.device = "cpu"
) -> tuple[torch.nn.Module, dict]:
    """Rebuild the stored DWARF and load its weights.

    Args:
        variant: if given, the variant the caller expects; a different stored variant is a ConfigError naming the
            file and both variants.
    Returns:
        (model in eval mode on map_location, meta) where meta holds variant, config, provenance, optimizer
        (state_dict or None), trainer_state (exactly as saved, or None) and scale: the
        ``distill.student.scale.TrainedScale`` the student learned at (its provenance's, or a shipped student's
        record's), or None where neither records one; the model carries it too, as ``model.trained_scale``.
    """
    from distill.student import DwarfConfig
    from distill.student.model import DWARF
    from distill.student.scale import trained_scale_of

    path = Path(path)
    blob = read_checkpoint(path, map_location)
    stored = blob["variant"]
    if variant is not None and variant != stored:
        raise ConfigError(f"{path}: checkpoint holds DWARF variant {stored!r}, but variant {variant!r} was requested")
    model = DWARF(DwarfConfig.from_dict(blob["config"]))
    try:
        model.load_state_dict(blob["model"], strict=True)
    except RuntimeError as e:
        raise ConfigError(f"{path}: weights do not fit DWARF variant {stored!r}: {str(e).splitlines()[0]}") from e
    model.to(map_location).eval()
    meta = {k: blob[k] for k in ("variant", "config", "provenance", "optimizer", "trainer_state")}
    meta["scale"] = model.trained_scale = trained_scale_of(path, blob["provenance"])  # distill.student.scale
    return model, meta

