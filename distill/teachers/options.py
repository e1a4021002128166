"""``--teacher-option KEY=VALUE``: each value converted to the type its teacher's constructor declares.

The forms (what the CLI's messages name): ``KEY=VALUE`` with KEY a keyword parameter of the teacher's constructor
(``device`` and ``weights`` have their own options); VALUE read by that parameter's annotation: ``true``/``false``
(also ``1``/``0``, ``yes``/``no``, ``on``/``off``) for a bool, a decimal for an int or float, text for a str or
path, and the path of a TOML file for a frozen-dataclass config (e.g. the OpenCV teachers' ``config``:
``[stereo]``, ``[flow]`` tables and their keys, as ``distill.tomlconf`` reads any config). A value that is not of
its type is a ConfigError naming the option and the type. ``HEAD.KEY=VALUE`` is KEY=VALUE for the inner teacher
HEAD of a composite teacher (``flow.iters=12``; distill.teachers.nested).
"""

from __future__ import annotations

import dataclasses
import inspect
import types
import typing
from pathlib import Path
from typing import Any

from distill.labels.errors import ConfigError

_TRUE, _FALSE = ("true", "1", "yes", "on"), ("false", "0", "no", "off")


def option_types(cls: type) -> dict[str, Any]:
    """Constructor parameter name → its annotation (the class object; None where unannotated), ``device`` apart."""
    try:
        hints = typing.get_type_hints(cls.__init__)
    except (NameError, TypeError):  # an annotation that does not resolve: values stay text
        hints = {}
    params = inspect.signature(cls).parameters.values()
    return {p.name: hints.get(p.name) for p in params if p.name != "device"
            and p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)}


def _members(tp: Any) -> tuple:
    """The types of an annotation, ``None`` left out (``X | None`` → (X,))."""
    if isinstance(tp, types.UnionType) or typing.get_origin(tp) is typing.Union:
        return tuple(t for t in typing.get_args(tp) if t is not type(None))
    return (tp,)


def describe(tp: Any) -> str:
    """The form a value of annotation ``tp`` takes on the command line, for messages."""
    kinds = _members(tp)
    if any(t is str or t is Path for t in kinds) or tp is None:
        return "text"
    if bool in kinds:
        return "true or false"
    if int in kinds:
        return "an integer"
    if float in kinds:
        return "a number"
    config = next((t for t in kinds if dataclasses.is_dataclass(t)), None)
    if config is not None:
        return f"a TOML file of {config.__name__}"
    return "text"


def convert(name: str, key: str, value: Any, tp: Any, prefix: str = "") -> Any:
    """``value`` (text from the command line; anything else is kept) as annotation ``tp`` asks; messages name the
    option as ``prefix + key`` (``flow.iters`` for the inner teacher of a composite, distill.teachers.nested)."""
    if not isinstance(value, str) or tp is None:
        return value
    kinds = _members(tp)
    if any(t is str or t is Path or t is Any for t in kinds):
        return value
    option = f"--teacher-option {prefix}{key}={value}"
    if bool in kinds:
        if value.lower() in _TRUE + _FALSE:
            return value.lower() in _TRUE
        raise ConfigError(f"{option}: teacher {name}'s {key} is true or false")
    for t in (int, float):
        if t in kinds:
            try:
                return t(value)
            except ValueError:
                raise ConfigError(f"{option}: teacher {name}'s {key} is {describe(t)}") from None
    config = next((t for t in kinds if dataclasses.is_dataclass(t)), None)
    if config is not None:
        from distill.tomlconf import loads

        path = Path(value)
        if not path.is_file():
            raise ConfigError(f"{option}: teacher {name}'s {key} is {describe(config)}; {path} is not a file")
        return loads(config, path.read_text(encoding="utf-8"), str(path))
    return value


def convert_options(name: str, cls: type, options: dict, prefix: str = "") -> dict:
    """Every option converted by :func:`convert` (keys the constructor does not take are left to the caller)."""
    types_ = option_types(cls)
    return {k: convert(name, k, v, types_.get(k), prefix) for k, v in options.items()}
