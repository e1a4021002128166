"""Pre-trained students shipped with the package, by name (distill/student/pretrained/catalog.py).

Each ``<record>.pt`` is a weights-only distill.student.checkpoint file (float16 weights; loading casts them to the
model's float32) and ``<record>.json`` says how it was made: the command that rebuilds it
(``distill reproduce pretrain --student <record>``), its sha256, the held-out rates measured on this very file
and the learning curve of its training run.

    model = load_student("tiny-synthetic")          # the default shipped student, or any checkpoint's path
    path = resolve_checkpoint(text, "--init")      # what --init and --checkpoint accept: a name or a path

A name is a catalog entry's (``names()``, the default first) or a record's own (``records()``: the names that
committed results and presets use); both resolve to the same file, whose sha256 is checked on every resolution.
"""

from __future__ import annotations

import json
from pathlib import Path

from distill.labels.errors import ConfigError, DataError
from distill.labels.shard import sha256_file
from distill.labels.within import within
from distill.student.pretrained.catalog import CATALOG, DEFAULT, Entry

HERE = Path(__file__).resolve().parent

__all__ = ["DEFAULT", "HERE", "Entry", "describe", "entry", "known", "load_pretrained", "load_student", "names",
           "pretrained_path", "records", "resolve_checkpoint"]


def names() -> tuple[str, ...]:
    """The shipped students' names, the default first."""
    return tuple(e.name for e in CATALOG)


def records() -> tuple[str, ...]:
    """The record files' names (``<record>.json``), sorted; each is also a name that resolves."""
    return tuple(sorted(p.stem for p in HERE.glob("*.json")))


def entry(name: str) -> Entry:
    """The catalog entry of a shipped name or of a record's name; ConfigError naming the shipped ones else."""
    for e in CATALOG:
        if name in (e.name, e.record):
            return e
    raise ConfigError(f"no shipped student {name!r}; shipped: {known()}")


def known() -> str:
    """The names for a message: ``tiny-synthetic (default), tiny-synth320-match, ...``."""
    return ", ".join(f"{n} (default)" if n == DEFAULT else n for n in names())


def pretrained_path(name: str) -> tuple[Path, dict]:
    """(path of the shipped ``.pt``, its record) after checking the file's sha256 against the record."""
    record_file = HERE / f"{entry(name).record}.json"
    if not record_file.is_file():
        raise DataError(record_file, "the shipped record is missing (an install without package data?)")
    record = json.loads(record_file.read_text())
    path = within(HERE, record["file"], record_file, "key file", "the shipped students' folder")
    if not path.is_file():
        raise DataError(path, "the shipped weights are missing (a clone without them?)")
    digest = sha256_file(path)
    if digest != record["sha256"]:
        raise DataError(path, f"sha256 {digest} differs from the recorded {record['sha256']}")
    return path, record


def _looks_like_path(text: str) -> bool:
    """Whether TEXT was meant as a file (a folder separator or a suffix such as .pt), not as a shipped name."""
    return "/" in text or "\\" in text or Path(text).suffix != ""


def resolve_checkpoint(value: str | Path, arg: str = "checkpoint") -> Path:
    """The checkpoint file that ``value`` names, for the option ``arg`` (``--init``, ``--checkpoint``).

    An existing path is taken as it is (checked to be a torch.save archive, distill.checks.checkpoint_file, or
    to be a ``.safetensors`` export);
    else a shipped name resolves to its file (sha256 checked). A missing path is a DataError (exit 1); a word
    that is neither is a ConfigError (exit 2) naming ``arg`` and the shipped names.
    """
    import distill.checks as _checks

    text = str(value)
    if Path(text).suffix == ".safetensors":  # an export's other form (weights + its .json): no zip to check
        return _checks.in_file(Path(text), arg)
    if Path(text).exists() or _looks_like_path(text):
        return _checks.checkpoint_file(Path(text), arg)
    if any(text in (e.name, e.record) for e in CATALOG):
        return pretrained_path(text)[0]
    raise ConfigError(f"{arg} {text!r}: no such file and no shipped student of that name; shipped: {known()} "
                      "(distill student list)")


def describe() -> list[dict]:
    """Every shipped student as ``distill student list`` prints it: name, aliases, default, when to use it,
    file, sha256 (checked against the file), size in bytes, recipe, its held-out scores (% outliers) and its
    trained scale (distill.student.scale.TrainedScale.to_dict: the frames of its record's synthetic tree, px)."""
    from distill.student.scale import from_record

    out = []
    for e in CATALOG:
        path, record = pretrained_path(e.name)
        scale = from_record(record)
        out.append({"name": e.name, "aliases": [e.record] if e.record != e.name else [],
                    "default": e.name == DEFAULT, "when": e.when, "file": path.name, "sha256": record["sha256"],
                    "bytes": path.stat().st_size, "recipe": record["command"], "scores": record["heldout"],
                    "scale": scale.to_dict() if scale is not None else None})
    return out


def load_pretrained(name: str, map_location: str = "cpu"):
    """(DWARF in eval mode, record) of a shipped student."""
    from distill.student.checkpoint import load_checkpoint

    path, record = pretrained_path(name)
    model, _ = load_checkpoint(path, map_location=map_location)
    return model, record


def load_student(name_or_path: str | Path = DEFAULT, device: str = "cpu"):
    """A DWARF ready for :func:`distill.predict_pair`: in eval mode, float32, on ``device``.

    Args:
        name_or_path: a shipped student's name (``distill student list``; default ``tiny-synthetic``) or the path
            of a checkpoint (``RUN/stage<i>_<name>.pt`` of ``distill train``, or its ``.safetensors``).
        device: ``cpu`` or ``cuda[:i]``.
    Raises ConfigError for an unknown name, DataError for a missing or corrupt file.
    """
    from distill.student.checkpoint import load_checkpoint

    model, _ = load_checkpoint(resolve_checkpoint(name_or_path, "name_or_path"), map_location=device)
    return model
