"""The lazy teacher registry: name → "module:Class". A teacher's heavy imports load only when used."""

from __future__ import annotations

import importlib
from typing import Any

from manifests.errors import ConfigError
from teachers.base import Teacher, TeacherInfo

TEACHERS: dict[str, str] = {
    "opencv": "teachers.opencv:OpenCVTeacher",
    "netdef-dispnet-css": "teachers.netdef.adapters:DispNetCSSTeacher",
    "netdef-flownet-css": "teachers.netdef.adapters:FlowNetCSSTeacher",
    "netdef-occ-fill": "teachers.netdef.adapters:OccFillTeacher",
    "netdef-sceneflow": "teachers.netdef.adapters:SceneFlowTeacher",
}


def teacher_class(name: str) -> type:
    """Import and return the class registered under ``name``; ConfigError for an unknown name."""
    if name not in TEACHERS:
        raise ConfigError(f"unknown teacher {name!r}; known: {', '.join(sorted(TEACHERS))}")
    module, _, cls = TEACHERS[name].partition(":")
    return getattr(importlib.import_module(module), cls)


def get_teacher(name: str, **kwargs: Any) -> Teacher:
    """The one factory: build the teacher ``name`` with its keyword options (weights=..., device=...)."""
    return teacher_class(name)(**kwargs)


def list_teachers() -> list[str]:
    """Registered names, sorted."""
    return sorted(TEACHERS)


def describe_teacher(name: str) -> TeacherInfo | str:
    """A teacher's ``TeacherInfo`` without loading weights, or ``"unavailable: <reason>"``.

    Uses the class's ``describe()`` classmethod when it has one (cheap: no model built), else builds the
    teacher with its defaults and asks ``info()``. Never raises for a teacher whose module is missing or
    broken: that is reported in the string, so ``distill teachers list`` always prints every row.
    """
    try:
        cls = teacher_class(name)
        describe = getattr(cls, "describe", None)
        return describe() if callable(describe) else cls().info()
    except ConfigError:
        raise
    except Exception as e:  # a missing optional module, a missing dependency, a broken import
        return f"unavailable: {type(e).__name__}: {e}"
