"""Pre-trained students shipped with the package.

Each ``<name>.pt`` is a weights-only distill.student.checkpoint file (float16 weights; loading casts them to the
model's float32) and ``<name>.json`` says how it was made: the command that rebuilds it
(``distill reproduce pretrain --student <name>``), its sha256, the held-out rates measured on this very file
and the learning curve of its training run.

    model, record = load_pretrained("tiny-synth640")
"""

from __future__ import annotations

import json
from pathlib import Path

from distill.labels.errors import ConfigError, DataError
from distill.labels.shard import sha256_file

HERE = Path(__file__).resolve().parent


def names() -> tuple[str, ...]:
    """The shipped students."""
    return tuple(sorted(p.stem for p in HERE.glob("*.json")))


def pretrained_path(name: str) -> tuple[Path, dict]:
    """(path of ``<name>.pt``, its record) after checking the file's sha256 against the record."""
    record_file = HERE / f"{name}.json"
    if not record_file.is_file():
        raise ConfigError(f"no shipped student {name!r}; shipped: {', '.join(names()) or 'none'}")
    record = json.loads(record_file.read_text())
    path = HERE / record["file"]
    if not path.is_file():
        raise DataError(path, "the shipped weights are missing (a clone without them?)")
    digest = sha256_file(path)
    if digest != record["sha256"]:
        raise DataError(path, f"sha256 {digest} differs from the recorded {record['sha256']}")
    return path, record


def load_pretrained(name: str, map_location: str = "cpu"):
    """(DWARF in eval mode, record) of a shipped student."""
    from distill.student.checkpoint import load_checkpoint

    path, record = pretrained_path(name)
    model, _ = load_checkpoint(path, map_location=map_location)
    return model, record
