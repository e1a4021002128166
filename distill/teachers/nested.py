"""Teachers inside composite teachers, and their options: ``--teacher-option HEAD.KEY=VALUE``.

A composite teacher names the constructor parameters that choose an inner teacher in its class attribute
``nested_teachers``: ``("flow",)`` for ``flow-stereo`` and the ``raft-stereo*`` teachers, ``("d1", "d2", "flow")``
for ``compose``. ``HEAD=NAME`` chooses the inner teacher (a registered name or module:Class) and every option
``HEAD.KEY=VALUE`` goes to it as ``KEY=VALUE``, typed by its constructor as any option is
(distill.teachers.options): ``flow.iters=12``, ``flow.weights=/path/raft.pth``, ``d1.config=stereo.toml``. KEY may
be dotted again for a composite inside a composite (``d1.flow.iters=2``: compose's D1 teacher's flow teacher). In a
recipe's ``[teacher_kwargs]`` the same keys are quoted (``"flow.iters" = 12``; a TOML table ``[teacher_kwargs.flow]``
reads as ``flow.KEY`` too, for the default inner teacher, since TOML cannot give ``flow`` a name and a table). An
inner teacher's options reach the run's config hash through that teacher's own ``config_hash()``, which the
composite digests.

The registry (distill.teachers.registry.build_teacher) hands each nested parameter to the constructor as a
:class:`TeacherSpec` (name, its options, the dotted option that names it); a constructor builds it with
:func:`distill.teachers.registry.build_inner`, which also takes a plain name from Python callers.
"""

from __future__ import annotations

import inspect
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any


@dataclass(frozen=True)
class TeacherSpec:
    """An inner teacher: its ``name``, its ``options`` (KEY → VALUE, dotted keys for its own inner teachers) and
    ``option``, the full dotted option that chose it (``flow``, ``d1.flow``), which messages name."""

    name: str
    options: Mapping[str, Any] = field(default_factory=dict)
    option: str = ""

    def __str__(self) -> str:
        return self.name


def nested_teachers(cls: type) -> tuple[str, ...]:
    """The constructor parameters of ``cls`` that choose an inner teacher (none for a plain teacher)."""
    return tuple(getattr(cls, "nested_teachers", ()))


def flatten(options: Mapping[str, Any]) -> dict[str, Any]:
    """Tables as dotted keys: ``{"flow": {"iters": 12}}`` (TOML's ``flow.iters = 12``) → ``{"flow.iters": 12}``."""
    out: dict[str, Any] = {}
    for key, value in options.items():
        if isinstance(value, Mapping):
            out.update({f"{key}.{k}": v for k, v in flatten(value).items()})
        else:
            out[key] = value
    return out


def split_options(options: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, dict[str, Any]]]:
    """(own options, HEAD → that inner teacher's options): ``flow.iters=12`` → ``{"flow": {"iters": "12"}}``."""
    own: dict[str, Any] = {}
    inner: dict[str, dict[str, Any]] = {}
    for key, value in flatten(options).items():
        head, dot, rest = key.partition(".")
        if dot:
            inner.setdefault(head, {})[rest] = value
        else:
            own[key] = value
    return own, inner


def inner_name(cls: type, head: str, own: Mapping[str, Any]) -> str:
    """The name of the inner teacher ``head`` of ``cls``: the option given, else the constructor's default."""
    if head in own:
        return str(own[head])
    default = inspect.signature(cls).parameters[head].default
    return str(default)
