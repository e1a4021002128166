"""`generate --overwrite` never deletes silently: it names the samples it replaces, and dropping another
configuration's labels outside the --sequences selection is refused unless --drop-unselected is given."""

from __future__ import annotations

import json

import pytest

from distill.labels.store import LabelStore
from tests.generate._tree import make_multiview
from tests.reliability.test_bad_inputs_manifest import _digest

DET = "tests.teachers._teacher:DetTeacher"
SEQ0 = ["kitti15/multiview/000000_00", "kitti15/multiview/000000_01"]
SEQ1 = ["kitti15/multiview/000001_00", "kitti15/multiview/000001_01"]


def _gen(cli, root, out, *extra):
    return cli("generate", "--root", root, "--split", "multiview", "--teacher", DET, "--out", out, "--workers", "0",
               "--shard-size", "3", *extra)


@pytest.fixture
def labelled(cli, tmp_path):
    """Both sequences labelled with scale 1 (one shard holds samples of both)."""
    root = make_multiview(tmp_path / "kitti", seqs=2, frames=3, w=48, h=32, seed=4)
    out = tmp_path / "labels"
    assert _gen(cli, root, out).code == 0
    return root, out


def _hashes(out) -> dict[str, str]:
    return {r["sample_id"]: r["config_hash"] for r in LabelStore(out).table().to_pylist()}


def test_dropping_outside_the_selection_is_refused(cli, labelled):
    root, out = labelled
    before = _digest(out)
    r = _gen(cli, root, out, "--teacher-option", "scale=2", "--sequences", "0", "--overwrite")
    assert r.code == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--drop-unselected" in lines[0], r.stderr
    assert "would drop 2 samples" in lines[0] and "multiview sequences 1 pairs 0-1" in lines[0]
    assert _digest(out) == before


def test_dry_run_names_what_is_replaced_and_dropped(cli, labelled):
    root, out = labelled
    before = _digest(out)
    r = _gen(cli, root, out, "--teacher-option", "scale=2", "--sequences", "0", "--overwrite", "--dry-run", "--json")
    assert r.code == 2 and "--drop-unselected" in r.stderr  # the plan is shown, then the run is refused
    plan = json.loads(r.stdout)
    assert plan["replace"] == 2 and plan["replace_ids"] == "multiview sequences 0 pairs 0-1"
    assert plan["drop"] == 2 and plan["drop_ids"] == "multiview sequences 1 pairs 0-1"
    r = _gen(cli, root, out, "--teacher-option", "scale=2", "--sequences", "0", "--overwrite", "--drop-unselected",
             "--dry-run")
    assert r.code == 0, r.stderr
    plan = dict(line.split(None, 1) for line in r.stdout.splitlines()[:-1])
    assert plan["drop_ids"] == "multiview sequences 1 pairs 0-1" and plan["refusal"] == "None"
    assert _digest(out) == before


def test_drop_unselected_drops_exactly_what_it_says(cli, labelled):
    root, out = labelled
    old = _hashes(out)
    r = _gen(cli, root, out, "--teacher-option", "scale=2", "--sequences", "0", "--overwrite", "--drop-unselected")
    assert r.code == 0, r.stderr
    assert "replaced 2 samples labelled with another configuration: multiview sequences 0 pairs 0-1" in r.stdout
    assert "dropped 2 samples outside the selection (--drop-unselected): multiview sequences 1 pairs 0-1" in r.stdout
    new = _hashes(out)
    assert sorted(new) == SEQ0 and all(new[s] != old[s] for s in SEQ0)
    assert cli("manifest", "verify", out).code == 0  # no orphan shard of the dropped samples is left


def test_overwrite_of_everything_needs_no_flag(cli, labelled):
    root, out = labelled
    r = _gen(cli, root, out, "--teacher-option", "scale=2", "--overwrite")
    assert r.code == 0, r.stderr
    assert "replaced 4 samples" in r.stdout and "dropped" not in r.stdout
    assert sorted(_hashes(out)) == SEQ0 + SEQ1 and len(set(_hashes(out).values())) == 1


def test_drop_unselected_needs_overwrite(cli, labelled):
    root, out = labelled
    r = _gen(cli, root, out, "--sequences", "0", "--drop-unselected")
    assert r.code == 2 and "--drop-unselected goes with --overwrite" in r.stderr
