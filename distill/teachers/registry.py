"""The lazy registry of label sources: name → "module:Class". A source's heavy imports load only when used.

``--teacher`` takes a registered name or ``module:Class`` (a custom Teacher); both resolve here, in
:func:`teacher_class`, and :func:`get_teacher` is the one factory. ``ALIASES`` maps the ``module:Class``
names that label sets and presets record for a registered class to its name.
"""

from __future__ import annotations

import importlib
import inspect
from typing import Any

from distill.labels.errors import ConfigError, DataError
from distill.teachers.base import LabelSource, TeacherInfo, reads_files
from distill.teachers.nested import TeacherSpec, inner_name, nested_teachers, split_options
from distill.teachers.options import convert_options, describe, option_types

TEACHERS: dict[str, str] = {
    "gt": "distill.teachers.gt:KittiGTSource",
    "opencv": "distill.teachers.opencv:OpenCVTeacher",
    "opencv-raw": "distill.teachers.opencv_raw:RawOpenCVTeacher",
    "opencv-flow": "distill.teachers.opencv_flow_teacher:OpenCVFlowTeacher",
    "flow-stereo": "distill.teachers.flow_stereo:FlowStereoTeacher",
    "compose": "distill.teachers.compose:ComposeTeacher",
    "netdef-dispnet-css": "distill.teachers.netdef.adapters:DispNetCSSTeacher",
    "netdef-flownet-css": "distill.teachers.netdef.adapters:FlowNetCSSTeacher",
    "netdef-occ-fill": "distill.teachers.netdef.adapters:OccFillTeacher",
    "netdef-sceneflow": "distill.teachers.netdef.adapters:SceneFlowTeacher",
    "raft": "distill.teachers.raft.teacher:RaftTeacher",
    "raft-small": "distill.teachers.raft.teacher:RaftSmallTeacher",
    "raft-stereo": "distill.teachers.raft.stereo_teacher:RaftStereoTeacher",
    "raft-stereo-realtime": "distill.teachers.raft.stereo_teacher:RaftStereoRealtimeTeacher",
    "student": "distill.teachers.student:StudentTeacher",
}
# Names by the module a class lived in, as committed Table 2 presets and their label sets record them.
ALIASES: dict[str, str] = {
    "distill.reproduce.teacher:RawOpenCVTeacher": "opencv-raw",
    "distill.student_teacher:StudentTeacher": "student",
}


def teacher_class(name: str) -> type:
    """The class of a registered name, an alias, or ``module:Class``; ConfigError naming --teacher otherwise."""
    name = ALIASES.get(name, name)
    if name in TEACHERS:
        module, _, cls = TEACHERS[name].partition(":")
        return getattr(importlib.import_module(module), cls)
    if ":" not in name:
        raise ConfigError(f"unknown teacher {name!r}; known: {', '.join(sorted(TEACHERS))}")
    module, _, cls = name.partition(":")
    try:
        found = getattr(importlib.import_module(module), cls, None)
    except ImportError as e:
        raise ConfigError(f"--teacher {name}: cannot import module {module!r} ({e})") from None
    if not isinstance(found, type):
        raise ConfigError(f"--teacher {name}: module {module!r} has no class {cls!r}")
    return found


def teacher_options(cls: type) -> list[str]:
    """The options a source takes: the keyword parameters its constructor names (``device`` is set apart)."""
    params = inspect.signature(cls).parameters.values()
    return [p.name for p in params if p.name != "device"
            and p.kind in (inspect.Parameter.POSITIONAL_OR_KEYWORD, inspect.Parameter.KEYWORD_ONLY)]


def check_options(name: str, options: dict, weights_arg: str = "--teacher-weights", prefix: str = "") -> None:
    """ConfigError for an option (or weights) the source ``name`` does not take: it would be ignored silently.

    Options ``HEAD.KEY`` go to the inner teacher HEAD of a composite (distill.teachers.nested) and are checked
    against it, recursively; ``prefix`` is the dotted option of ``name`` itself (``flow.`` inside flow-stereo), so
    every message names the full dotted option.
    """
    cls = teacher_class(name)
    own, inner = split_options(options)
    takes, heads = teacher_options(cls), nested_teachers(cls)
    if own and not takes:
        what = f"--teacher-option {prefix}..." if prefix else f"{weights_arg} or --teacher-option"
        raise ConfigError(f"--teacher {name} takes no {what} (got {sorted(prefix + k for k in own)})")
    for key in own:
        if key in takes:
            continue
        if key == "weights":
            raise ConfigError(f"{f'--teacher-option {prefix}weights' if prefix else weights_arg}: "
                              f"teacher {name} takes no weights file")
        forms = option_types(cls)
        listed = ", ".join([f"{prefix}{k}=<{describe(forms[k])}>" for k in takes if k != "weights"]
                           + [f"{prefix}{h}.<an option of its {h} teacher>" for h in heads]) or "none"
        raise ConfigError(f"--teacher-option {prefix}{key}: teacher {name} takes no option {key!r} (its options: "
                          f"{listed})")
    for head, opts in inner.items():
        if head not in heads:
            first = f"{prefix}{head}.{next(iter(opts))}"
            nests = f"its inner teachers: {', '.join(prefix + h for h in heads)}" if heads else "it nests no teacher"
            raise ConfigError(f"--teacher-option {first}: teacher {name} has no inner teacher {head!r} ({nests})")
        chosen = inner_name(cls, head, own)
        try:
            teacher_class(chosen)
        except ConfigError as e:
            raise ConfigError(f"--teacher-option {prefix}{head}={chosen}: {e}") from None
        check_options(chosen, opts, weights_arg, f"{prefix}{head}.")
    convert_options(name, cls, own, prefix)  # a value not of its type: refused before anything runs


def teacher_names(name: str, options: dict) -> list[str]:
    """``name`` and the names of all its inner teachers, recursively, as ``options`` choose them (unchecked)."""
    cls = teacher_class(name)
    own, inner = split_options(options)
    out = [name]
    for head in nested_teachers(cls):
        out += teacher_names(inner_name(cls, head, own), inner.get(head, {}))
    return out


def check_labels(name: str, split: str | None = None) -> None:
    """ConfigError when ``name`` cannot label (its ``cannot_label``), or cannot label ``split`` (its ``splits``)."""
    cls = teacher_class(name)
    why = getattr(cls, "cannot_label", None)
    if why:
        raise ConfigError(f"--teacher {name} cannot label: {why}")
    splits = getattr(cls, "splits", None)
    if split is not None and splits is not None and split not in splits:
        raise ConfigError(f"--teacher {name} labels only the {' and '.join(splits)} split (got --split {split})")


def get_teacher(name: str, device: str = "cpu", **options: Any) -> LabelSource:
    """The one factory: the source ``name`` on ``device`` with its keyword options (weights=..., ...; ``flow.iters``
    and other dotted keys for a composite's inner teachers, distill.teachers.nested).

    ConfigError for an option it does not take or a value its constructor refuses (e.g. scale=abc).
    """
    return build_teacher(name, device, options)


def build_teacher(name: str, device: str, options: dict, prefix: str = "") -> LabelSource:
    """:func:`get_teacher` for the teacher whose own options are named ``prefix + KEY`` (``flow.`` for the flow
    teacher inside flow-stereo): each nested parameter reaches the constructor as a TeacherSpec."""
    cls = teacher_class(name)
    check_options(name, options, prefix=prefix)
    own, inner = split_options(options)
    kwargs = convert_options(name, cls, own, prefix)
    for head in nested_teachers(cls):
        kwargs[head] = TeacherSpec(inner_name(cls, head, own), inner.get(head, {}), prefix + head)
    try:
        return cls(device=device, **kwargs)
    except (ConfigError, DataError):
        raise
    except (TypeError, ValueError) as e:
        where = f"--teacher-option {prefix[:-1]}={name}" if prefix else f"--teacher {name}"
        raise ConfigError(f"{where}: cannot build it with options {options} ({e})") from None


def labels_from_files(source: str) -> bool:
    """Whether the manifest rows of ``source`` (a row's ``source`` column) were read from files by a registered
    FileSource (the GT import), not predicted; False for a name the registry does not hold (a custom teacher)."""
    name = ALIASES.get(source, source)
    return name in TEACHERS and reads_files(teacher_class(name))


def list_teachers() -> list[str]:
    """Registered names, sorted."""
    return sorted(TEACHERS)


def describe_teacher(name: str) -> TeacherInfo | str:
    """A source's ``TeacherInfo`` without loading weights, or ``"unavailable: <reason>"``.

    Uses the class's ``describe()`` classmethod when it has one (cheap: no model built), else builds the
    source with its defaults and asks ``info()``. Never raises for a source whose module is missing or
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


def teacher_status(name: str) -> str:
    """``ok``, ``cannot label: <why>`` or ``unavailable: <reason>``: what ``distill teachers list`` shows."""
    info = describe_teacher(name)
    if isinstance(info, str):
        return info
    why = getattr(teacher_class(name), "cannot_label", None)
    return f"cannot label: {why}" if why else "ok"


def build_inner(value: str | TeacherSpec, device: str, option: str) -> Any:
    """The inner teacher ``value`` (a TeacherSpec, or a plain name chosen by the parameter ``option``) on ``device``.

    ConfigError naming the dotted option when it cannot be built (an unknown name, an option refused, no weights).
    """
    spec = value if isinstance(value, TeacherSpec) else TeacherSpec(str(value), {}, option)
    try:
        return build_teacher(spec.name, device, dict(spec.options), prefix=f"{spec.option}.")
    except ConfigError as e:
        if str(e).startswith("--teacher-option "):  # already names the dotted option
            raise
        # an inner teacher's weights file is its option HEAD.weights; --teacher-weights is the outer teacher's
        why = str(e).replace("--teacher-weights FILE", f"--teacher-option {spec.option}.weights=FILE")
        raise ConfigError(f"--teacher-option {spec.option}={spec.name}: {why}") from None
