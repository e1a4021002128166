"""A teacher's imported weights: a safetensors file whose metadata names the teacher it holds."""

from __future__ import annotations

from pathlib import Path

from distill.labels.errors import DataError


def read_teacher_safetensors(path: Path, teacher: str) -> dict:
    """Name -> tensor of the safetensors file ``path``; DataError naming the file when it does not read or holds
    another teacher's weights (metadata ``teacher``)."""
    from safetensors import safe_open
    from safetensors.torch import load_file

    try:
        with safe_open(str(path), "pt") as f:
            meta = f.metadata() or {}
        state = load_file(str(path))
    except Exception as e:  # safetensors raises its own error types for truncated/garbled files
        raise DataError(path, f"not a readable safetensors file: {e}") from None
    if meta.get("teacher") not in (None, teacher):
        raise DataError(path, f"holds weights for {meta['teacher']}, not {teacher}")
    return state
