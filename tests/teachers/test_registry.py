"""distill.teachers.registry: every label source the project ships is registered and resolved here, one factory builds
them, and a registered name that cannot label says so before any work."""

from __future__ import annotations

from pathlib import Path

import pytest

from distill.labels.errors import ConfigError
from distill.teachers.base import reads_files
from distill.teachers.registry import (
    check_labels,
    check_options,
    get_teacher,
    labels_from_files,
    list_teachers,
    teacher_class,
    teacher_status,
)


def test_every_shipped_source_is_registered():
    names = set(list_teachers())
    assert {"gt", "opencv", "opencv-raw", "netdef-dispnet-css", "netdef-flownet-css", "netdef-occ-fill",
            "netdef-sceneflow"} <= names


def test_the_table2_module_name_resolves_to_the_registered_class():
    from distill.teachers.opencv_raw import RawOpenCVTeacher

    assert teacher_class("distill.reproduce.teacher:RawOpenCVTeacher") is RawOpenCVTeacher
    assert teacher_class("opencv-raw") is RawOpenCVTeacher


def test_module_class_names_resolve_in_the_registry():
    from tests.teachers._teacher import DetTeacher

    assert teacher_class("tests.teachers._teacher:DetTeacher") is DetTeacher
    with pytest.raises(ConfigError, match="--teacher no_such_mod:Cls: cannot import"):
        teacher_class("no_such_mod:Cls")
    with pytest.raises(ConfigError, match="has no class 'Nope'"):
        teacher_class("tests.teachers._teacher:Nope")
    with pytest.raises(ConfigError, match="unknown teacher 'opencvv'"):
        teacher_class("opencvv")


def test_gt_is_a_file_source_with_the_same_factory():
    gt = get_teacher("gt")
    assert reads_files(gt) and not reads_files(get_teacher("opencv"))
    assert gt.info().name == "gt" and gt.config_hash() == ""
    assert labels_from_files("gt") and not labels_from_files("opencv") and not labels_from_files("det")


def test_split_and_option_limits_are_the_sources_own():
    check_labels("gt", "training")
    with pytest.raises(ConfigError, match="--teacher gt labels only the training split .*--split multiview"):
        check_labels("gt", "multiview")
    with pytest.raises(ConfigError, match="--teacher gt takes no --teacher-weights or --teacher-option"):
        check_options("gt", {"a": "1"})
    with pytest.raises(ConfigError, match="--teacher-option foo: teacher opencv takes no option 'foo'"):
        get_teacher("opencv", foo="1")


def test_a_source_that_cannot_label_says_so_and_generate_refuses_it(tmp_path):
    from distill.generate.plan import GenerateConfig, check_config

    assert teacher_status("netdef-occ-fill").startswith("cannot label: a stage of netdef-sceneflow")
    assert teacher_status("opencv") == teacher_status("gt") == "ok"
    cfg = GenerateConfig(root=Path(tmp_path), split="multiview", teacher="netdef-occ-fill", out=tmp_path / "out")
    with pytest.raises(ConfigError, match="--teacher netdef-occ-fill cannot label"):
        check_config(cfg)
