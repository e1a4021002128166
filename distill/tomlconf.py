"""Frozen dataclasses as TOML and back: the one way a recipe is written, read and printed.

``dumps(obj)`` writes every field of a dataclass tree (nested dataclasses become tables, tuples arrays); a field
that is None is left out, and reading fills it with its default, which must then be None too (checked on writing).
``loads(cls, text, source)`` builds ``cls`` from TOML, refusing unknown keys, values of the wrong type and numbers
outside their field's range (distill.checks.ranged) with one line that names the source and the key.
``loads(cls, dumps(x)) == x`` and ``dumps(loads(cls, dumps(x))) == dumps(x)``, byte for byte (a test).
"""

from __future__ import annotations

import dataclasses
import math
import sys
import types
import typing
from typing import Any

import tomli_w

from distill.checks import check_field
from distill.labels.errors import ConfigError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def to_dict(obj: Any, where: str = "") -> dict:
    """A dataclass as a TOML-ready dict: None fields dropped, tuples as lists, nested dataclasses as dicts."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        key = f"{where}{f.name}"
        if value is None:
            if _default(f) is not None:
                raise ConfigError(f"{key}: None cannot be written to TOML where the default is {_default(f)!r}")
            continue
        out[f.name] = _plain(value, key)
    return out


def _plain(value: Any, key: str) -> Any:
    if dataclasses.is_dataclass(value):
        return to_dict(value, key + ".")
    if isinstance(value, (tuple, list)):
        return [_plain(v, key) for v in value]
    if isinstance(value, dict):
        return {str(k): _plain(v, f"{key}.{k}") for k, v in value.items()}
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{key}: {value} is not a finite number")
    return value


def _default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def dumps(obj: Any) -> str:
    """The TOML text of a dataclass tree (tomli-w: keys in field order, tables after the plain keys)."""
    return tomli_w.dumps(to_dict(obj))


def from_dict(cls: type, data: dict, source: str, where: str = "") -> Any:
    """``cls`` built from ``data``; ConfigError naming ``source`` and the key for an unknown key or a bad value."""
    if not isinstance(data, dict):
        raise ConfigError(f"{source}: {where.rstrip('.') or 'the recipe'} must be a table, got {type(data).__name__}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise ConfigError(f"{source}: unknown key {where}{unknown[0]} (known: {', '.join(fields)})")
    kwargs = {}
    for name, f in fields.items():
        key = f"{where}{name}"
        if name in data:
            kwargs[name] = _convert(hints[name], data[name], source, key)
            check_field(cls, name, kwargs[name], f"{source}: {key}")
        elif _default(f) is dataclasses.MISSING:
            raise ConfigError(f"{source}: missing key {key}")
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{source}: {where.rstrip('.') or cls.__name__}: {e}") from None


def _convert(tp: Any, value: Any, source: str, key: str) -> Any:
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        options = [a for a in args if a is not type(None)]
        errors = []
        for option in options:
            try:
                return _convert(option, value, source, key)
            except ConfigError as e:
                errors.append(e)
        raise errors[0]
    if dataclasses.is_dataclass(tp):
        return from_dict(tp, value, source, key + ".")
    if origin is tuple:
        if not isinstance(value, list):
            raise ConfigError(f"{source}: {key} must be an array, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v, source, key) for v in value)
        if len(value) != len(args):
            raise ConfigError(f"{source}: {key} must hold {len(args)} values, got {len(value)}")
        return tuple(_convert(a, v, source, key) for a, v in zip(args, value, strict=True))
    if origin is dict or tp is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"{source}: {key} must be a table, got {value!r}")
        return dict(value)
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            raise ConfigError(f"{source}: {key} must be a finite number, got {value!r}")
        return float(value)
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{source}: {key} must be an integer, got {value!r}")
        return value
    if tp is bool or tp is str:
        if not isinstance(value, tp):
            raise ConfigError(f"{source}: {key} must be {'true or false' if tp is bool else 'a string'}, "
                              f"got {value!r}")
        return value
    return value


def parse_value(raw: str) -> Any:
    """A command-line value as TOML reads it (``1e-3``, ``[320, 128]``, ``true``, ``"x"``), else the plain string."""
    try:
        return tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        return raw.strip()


def apply_set(data: dict, item: str, option: str = "--set") -> dict:
    """``data`` with one ``KEY.SUB=VALUE`` applied (a copy; tables on the way are created)."""
    key, eq, raw = item.partition("=")
    path = key.strip().split(".")
    if not eq or not all(path):
        raise ConfigError(f"{option} {item}: expected KEY=VALUE or SECTION.KEY=VALUE (e.g. train.steps=600)")
    out = dict(data)
    node = out
    for part in path[:-1]:
        child = node.get(part, {})
        if not isinstance(child, dict):
            raise ConfigError(f"{option} {item}: {part} is a value, not a table")
        node[part] = dict(child)
        node = node[part]
    node[path[-1]] = parse_value(raw)
    return out


def loads(cls: type, text: str, source: str) -> Any:
    """``cls`` from TOML text; a syntax error names ``source`` and the line."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{source}: not valid TOML ({e})") from None
    return from_dict(cls, data, source)
