"""Checks of user arguments that several commands share: paths, label sets, devices, numbers.

Each failure is a ConfigError (exit 2) whose one line names the argument and its value, raised before a
command writes anything. The library functions behind the commands (generate, train) call them too, so
a Python caller gets the same refusals.
"""

from __future__ import annotations

import os
import re
from pathlib import Path

from manifests.errors import ConfigError
from manifests.manifest import label_set_problem

_CUDA = re.compile(r"cuda(?::(\d+))?")


def _file_above(path: Path) -> Path | None:
    """The nearest existing ancestor of ``path`` when it is not a folder (nothing can be created under it)."""
    for parent in path.absolute().parents:
        if parent.exists():
            return None if parent.is_dir() else parent
    return None


def _writable_from(path: Path, arg: str) -> None:
    """ConfigError when ``path`` cannot be created: an ancestor is a file, or the nearest folder is read-only."""
    blocker = _file_above(path)
    if blocker is not None:
        raise ConfigError(f"{arg} {path}: {blocker} is a file, not a folder")
    nearest = next((p for p in (path.absolute(), *path.absolute().parents) if p.exists()), None)
    if nearest is not None and not os.access(nearest, os.W_OK | os.X_OK):
        raise ConfigError(f"{arg} {path}: {nearest} is not writable")


def out_dir(path: Path | str, arg: str) -> Path:
    """A folder the command will create or write into."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise ConfigError(f"{arg} {path}: is a file, not a folder")
    _writable_from(path, arg)
    return path


def out_file(path: Path | str, arg: str) -> Path:
    """A file the command will create or replace."""
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{arg} {path}: is a folder, not a file")
    _writable_from(path, arg)
    return path


def in_dir(path: Path | str, arg: str) -> Path:
    """A folder the command reads."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{arg} {path}: does not exist")
    if not path.is_dir():
        raise ConfigError(f"{arg} {path}: is a file, not a folder")
    return path


def in_file(path: Path | str, arg: str) -> Path:
    """A file the command reads."""
    path = Path(path)
    if not path.exists():
        raise ConfigError(f"{arg} {path}: does not exist")
    if path.is_dir():
        raise ConfigError(f"{arg} {path}: is a folder, not a file")
    return path


def labels_dir(path: Path | str, arg: str = "LABELS") -> Path:
    """A labels folder written by ``distill generate`` (its files' integrity is checked when they are read)."""
    path = Path(path)
    why = label_set_problem(path)
    if why is not None:
        raise ConfigError(f"{arg} {path}: {why}")
    return path


def device(text: str, arg: str = "--device", local: bool = True) -> str:
    """``cpu`` or ``cuda[:i]``; with ``local``, a CUDA device must exist on this machine (not just be named)."""
    if text == "cpu":
        return text
    m = _CUDA.fullmatch(text or "")
    if m is None:
        raise ConfigError(f"{arg} must be cpu or cuda[:i], got {text!r}")
    if not local:
        return text
    import torch

    n = torch.cuda.device_count() if torch.cuda.is_available() else 0
    if n == 0:
        raise ConfigError(f"{arg} {text}: this machine has no CUDA device (torch sees none); use --device cpu")
    if m.group(1) is not None and int(m.group(1)) >= n:
        raise ConfigError(f"{arg} {text}: this machine has {n} CUDA device(s) (cuda:0-{n - 1})")
    return text


def at_least(value: int | float | None, low: int | float, arg: str) -> None:
    """ConfigError when a number given for ``arg`` is below ``low`` (None: not given, nothing to check)."""
    if value is not None and value < low:
        raise ConfigError(f"{arg} must be ≥ {low}, got {value}")
