"""Checks of user arguments that several commands share: paths, label sets, devices, numbers.

Each failure is one line naming the argument and its value, raised before a command writes anything: an
input that does not exist is a DataError (exit 1, a bad file, as for a broken one); everything else (an
input of the wrong kind, an output that cannot be created, a bad number or device) is a ConfigError (exit
2, usage). The library functions behind the commands (generate, train) call them too, so a Python caller
gets the same refusals.

Numbers have one mechanism: a dataclass field declares its allowed range with ``ranged(default, low, high)``
(``dataclasses.field`` metadata ``{"range": Range(...)}``), and ``check_value`` / ``check_fields`` hold a value
against it, naming the option or key as the user wrote it. The CLI's option checks, TOML config and recipe
loading (distill.tomlconf, distill.training.config_file) and the dataclasses' own ``__post_init__`` all call them.
"""

from __future__ import annotations

import dataclasses
import math
import os
import re
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from distill.labels.errors import ConfigError, DataError
from distill.labels.manifest import label_set_problem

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
    mode = os.W_OK | os.X_OK if nearest is not None and nearest.is_dir() else os.W_OK
    if nearest is not None and not os.access(nearest, mode):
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


def _exists(path: Path, arg: str) -> None:
    if not path.exists():
        raise DataError(path, f"does not exist ({arg})")


def in_dir(path: Path | str, arg: str) -> Path:
    """A folder the command reads."""
    path = Path(path)
    _exists(path, arg)
    if not path.is_dir():
        raise ConfigError(f"{arg} {path}: is a file, not a folder")
    return path


def in_file(path: Path | str, arg: str) -> Path:
    """A file the command reads."""
    path = Path(path)
    _exists(path, arg)
    if path.is_dir():
        raise ConfigError(f"{arg} {path}: is a folder, not a file")
    return path


def checkpoint_file(path: Path | str, arg: str) -> Path:
    """A student checkpoint: an existing file in torch.save's zip format (DataError, exit 1, when it is not)."""
    import zipfile

    path = in_file(path, arg)
    if not zipfile.is_zipfile(path):
        raise DataError(path, f"{arg}: not a checkpoint written by distill train (not a torch.save zip archive)")
    return path


def labels_dir(path: Path | str, arg: str = "LABELS") -> Path:
    """A labels folder written by ``distill generate`` (its files' integrity is checked when they are read)."""
    path = Path(path)
    _exists(path, arg)
    why = label_set_problem(path)
    if why is not None:
        raise ConfigError(f"{arg} {path}: {why}")
    return path


def device(text: str, arg: str = "--device", local: bool = True) -> str:
    """``cpu``, ``auto`` or ``cuda[:i]``; with ``local``, a CUDA device must exist on this machine (not just be
    named). ``auto`` picks CUDA only where there is one, so it always passes."""
    if text in ("cpu", "auto"):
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


MAX_SEED = 2**32 - 1  # the largest seed numpy and torch both take
RANGE = "range"  # the dataclasses.field metadata key of a number's allowed range


@dataclasses.dataclass(frozen=True)
class Range:
    """Allowed values of a number (and of each item of a list of numbers): low ≤ v ≤ high, None: unbounded;
    ``open_low`` / ``open_high`` exclude the bound itself (a learning rate > 0). nan and ±inf never pass."""

    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False

    def words(self) -> str:
        """The range as the error says it: ``≥ 1``, ``> 0``, ``in [0, 1]``, ``in (0, 1)``."""
        if self.high is None:
            return f"{'>' if self.open_low else '≥'} {self.low}" if self.low is not None else "a finite number"
        if self.low is None:
            return f"{'<' if self.open_high else '≤'} {self.high}"
        return f"in {'(' if self.open_low else '['}{self.low}, {self.high}{')' if self.open_high else ']'}"

    def holds(self, v: float) -> bool:
        """Whether the number ``v`` is finite and inside the range."""
        if isinstance(v, float) and not math.isfinite(v):  # an int of any size compares exactly
            return False
        if self.low is not None and (v <= self.low if self.open_low else v < self.low):
            return False
        return self.high is None or (v < self.high if self.open_high else v <= self.high)


def ranged(default: Any = dataclasses.MISSING, low: float | None = None, high: float | None = None, *,
           open_low: bool = False, open_high: bool = False) -> Any:
    """A dataclass field whose number must lie in ``Range(low, high, open_low, open_high)`` (see check_fields)."""
    return dataclasses.field(default=default, metadata={RANGE: Range(low, high, open_low, open_high)})


def field_range(cls: type, name: str) -> Range | None:
    """The Range a field of dataclass ``cls`` declares, None when it declares none (or is no field)."""
    f = {f.name: f for f in dataclasses.fields(cls)}.get(name)
    return None if f is None else f.metadata.get(RANGE)


def _numbers(value: object) -> list:
    items = value if isinstance(value, list | tuple) else (value,)
    return [v for v in items if isinstance(v, int | float) and not isinstance(v, bool)]


def check_value(value: object, rng: Range | None, arg: str) -> None:
    """ConfigError ``{arg} must be {range}, got {value}`` when a number of ``value`` (a number or a list of them)
    is nan, ±inf or outside ``rng``; strings, None and booleans are the type checks' business."""
    if rng is None:
        return
    for v in _numbers(value):
        if not rng.holds(v):
            raise ConfigError(f"{arg} must be {rng.words()}, got {value}")


def check_field(cls: type, name: str, value: object, arg: str) -> None:
    """``value`` held against the range that field ``name`` of ``cls`` declares; ``arg`` is what the user wrote
    (``--noise``, ``--set train.lr0``, ``config.toml: [train] lr0``)."""
    check_value(value, field_range(cls, name), arg)


def check_fields(obj: Any, values: Mapping[str, object] | None = None, args: Mapping[str, str] | None = None,
                 prefix: str = "") -> None:
    """Every ranged field of dataclass ``obj`` (a class or an instance): the values of ``values`` (default: the
    instance's own), each named ``args[name]`` where given, else ``prefix + name``."""
    cls = obj if isinstance(obj, type) else type(obj)
    if values is None:
        values = {f.name: getattr(obj, f.name) for f in dataclasses.fields(cls)}
    args = args or {}
    for name, value in values.items():
        check_field(cls, name, value, args.get(name, prefix + name))


def _type_ok(value: object, hint: object) -> bool:
    """Whether a TOML value fits a dataclass field's type (int, float, str, fixed-length tuples, tuple[float, ...],
    unions, None)."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return any(_type_ok(value, h) for h in args)
    if hint is type(None):
        return value is None
    if isinstance(value, bool):  # TOML true/false is not a number
        return hint is bool
    if hint is float:
        return isinstance(value, int | float)
    if typing.get_origin(hint) is tuple and args[-1:] == (Ellipsis,):  # tuple[float, ...]: any length
        return isinstance(value, list | tuple) and all(_type_ok(v, args[0]) for v in value)
    if typing.get_origin(hint) is tuple:
        return (isinstance(value, list | tuple) and len(value) == len(args)
                and all(_type_ok(v, h) for v, h in zip(value, args, strict=True)))
    return isinstance(hint, type) and isinstance(value, hint)


def _type_words(hint: object) -> str:
    names = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        return " or ".join(_type_words(h) for h in typing.get_args(hint) if h is not type(None))
    if typing.get_origin(hint) is tuple and typing.get_args(hint)[-1:] == (Ellipsis,):
        return f"a list of {_type_words(typing.get_args(hint)[0]).split(' ', 1)[1]}s"
    if typing.get_origin(hint) is tuple:
        return f"a list of {len(typing.get_args(hint))} integers"
    return names.get(hint, str(hint))


def config_fields(path: Path | str, section: str, values: dict, cls: type) -> None:
    """ConfigError naming ``[section] key`` for a value of the wrong type or outside the field's declared range.

    Types and ranges come from the fields of dataclass ``cls`` (``ranged``); a range applies to a number and to
    each item of a list. ``path`` is the file, ``--set`` or ``FILE with --set``.
    """
    hints = typing.get_type_hints(cls)
    for key, value in values.items():
        if key not in hints:
            continue  # unknown keys are the caller's message
        where = f"{path}: [{section}] {key}"
        if not _type_ok(value, hints[key]):
            raise ConfigError(f"{where} must be {_type_words(hints[key])}, got {value!r}")
        check_value(value, field_range(cls, key) or Range(), where)  # nan, inf: never, ranged or not
