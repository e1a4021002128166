"""Fixtures of the reliability suite: the tiny multiview tree and its uninterrupted reference labels."""

from __future__ import annotations

import pytest

from tests.conftest import run_cli
from tests.reliability import _gen


@pytest.fixture(scope="session")
def mv_tree(tmp_path_factory):
    return _gen.tree(tmp_path_factory.mktemp("mv") / "kitti")


@pytest.fixture(scope="session")
def mv_reference(mv_tree, tmp_path_factory):
    """(LABELS of one uninterrupted run, its labels by id)."""
    out = tmp_path_factory.mktemp("mv_ref") / "labels"
    r = run_cli(*_gen.gen_args(mv_tree, out))
    assert r.code == 0, r.stderr
    return out, _gen.labels_of(out)
