"""compose: each component from its chosen teacher, recorded per component in the manifest's provenance."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from distill.generate.plan import GenerateConfig
from distill.generate.run import provenance
from distill.labels.errors import ConfigError
from distill.labels.store import LabelStore
from distill.teachers.registry import get_teacher
from tests.generate._tree import make_multiview
from tests.teachers.test_opencv import _batch, _sample

OPTS = {"d1": "flow-stereo", "d2": "opencv", "flow": "opencv-flow"}


def test_components_come_from_their_teachers():
    batch = _batch([_sample(0, d1=7, u=3, v=-2, d2=9)])
    got = get_teacher("compose", **OPTS).predict(*batch)[0]
    by = {name: get_teacher(name).predict(*batch)[0] for name in set(OPTS.values())}
    for c, name in OPTS.items():
        assert np.array_equal(got.get(c), by[name].get(c)), c
        assert np.array_equal(got.valid[c], by[name].valid[c]), c
        assert np.array_equal(got.confidence[c], by[name].confidence[c]), c


def test_a_changed_component_changes_version_config_hash_and_run_key():
    def prov(**opts):
        return provenance(GenerateConfig(root=Path("."), split="multiview", teacher="compose", out=Path("l"),
                                         teacher_kwargs=opts))

    a, b = prov(**OPTS), prov(**{**OPTS, "d2": "flow-stereo"})
    assert a.teacher_version.startswith("1[d1=flow-stereo@1.0+opencv-flow@1.0,d2=opencv@1.0+cv")
    assert a.teacher_version.endswith(",flow=opencv-flow@1.0]")
    assert a.config_hash != b.config_hash and a.run_key != b.run_key


def test_manifest_records_each_components_teacher(cli, tmp_path):
    root = make_multiview(tmp_path / "kitti", seqs=1, frames=2, w=96, h=48)
    out = tmp_path / "labels"
    r = cli("generate", "--root", root, "--split", "multiview", "--teacher", "compose", "--out", out,
            "--workers", "0", *[a for c, n in OPTS.items() for a in ("--teacher-option", f"{c}={n}")])
    assert r.code == 0, r.stderr
    store = LabelStore(out)
    row = store.row(store.ids()[0])
    assert row["teacher"] == "compose" and row["source"] == "compose"
    assert "d1=flow-stereo@" in row["teacher_version"] and "d2=opencv@" in row["teacher_version"]
    assert "flow=opencv-flow@" in row["teacher_version"]
    assert set(store.read(store.ids()[0]).confidence) == {"d1", "d2", "flow"}


def test_refusals():
    with pytest.raises(ConfigError, match="does not label d1"):
        get_teacher("compose", d1="opencv-flow")
    with pytest.raises(ConfigError, match="reads files"):
        get_teacher("compose", flow="gt")
