"""Self-repair: a label set whose shards are deleted, truncated or bit-flipped, or whose manifest/CURRENT is lost,
is brought back by `distill manifest repair` (and, for deleted and truncated shards, by `distill generate`):
verify passes again and every array equals an uninterrupted run's."""

from __future__ import annotations

import json
import shutil

import pytest

from distill.labels.manifest import Manifest
from tests.reliability import _gen
from tests.reliability.figures import record


def _shards(out) -> list:
    return sorted((out / "shards").rglob("*.h5"))


def _delete(out) -> None:
    _shards(out)[1].unlink()


def _truncate(out) -> None:
    p = _shards(out)[2]
    p.write_bytes(p.read_bytes()[: p.stat().st_size // 2])


def _flip(out) -> None:
    p = _shards(out)[0]
    data = bytearray(p.read_bytes())
    data[len(data) // 2] ^= 0x40
    p.write_bytes(bytes(data))


def _lose_current(out) -> None:
    (out / "manifest" / "CURRENT").unlink()


def _lose_current_and_delete(out) -> None:
    _lose_current(out)
    _delete(out)


DAMAGE = {"deleted-shard": _delete, "truncated-shard": _truncate, "bit-flipped-shard": _flip,
          "lost-CURRENT": _lose_current, "lost-CURRENT+deleted-shard": _lose_current_and_delete}


@pytest.fixture
def damaged(mv_reference, tmp_path, request):
    out = tmp_path / "labels"
    shutil.copytree(mv_reference[0], out)
    DAMAGE[request.param](out)
    return out


def _assert_like_reference(cli, out, ref) -> None:
    r = cli("manifest", "verify", out)
    assert r.code == 0, r.stdout
    assert not _gen.same_labels(_gen.labels_of(out), ref[1])
    assert not _gen.leftovers(out)
    assert len(_shards(out)) == Manifest(out).read()[1].num_rows  # no orphan file left


@pytest.mark.parametrize("damaged", list(DAMAGE), indirect=True)
def test_repair_restores_an_undamaged_run(cli, damaged, mv_reference):
    out = damaged
    assert cli("manifest", "verify", out).code == 1
    dry = cli("manifest", "repair", out, "--dry-run", "--json")
    assert dry.code == 0, dry.stderr
    assert cli("manifest", "verify", out).code == 1  # the dry run changed nothing
    r = cli("manifest", "repair", out, "--json")
    assert r.code == 0, (r.stdout, r.stderr)
    res = json.loads(r.stdout)
    assert res["ok"] and not res["pending"]
    assert res["relabelled"] == res["marked"] == 2 * len(res["damaged"])  # shards of 2 samples
    _assert_like_reference(cli, out, mv_reference)
    again = json.loads(cli("manifest", "repair", out, "--json").stdout)  # a healthy set: nothing to do
    assert again["marked"] == 0 and again["removed"] == [] and again["restored_generation"] is None
    record("repairs")


@pytest.mark.parametrize("damaged", ["deleted-shard", "truncated-shard"], indirect=True)
def test_generate_relabels_a_deleted_or_truncated_shard(cli, damaged, mv_tree, mv_reference):
    r = cli(*_gen.gen_args(mv_tree, damaged))
    assert r.code == 0 and "labelled 2 samples" in r.stdout, (r.stdout, r.stderr)
    _assert_like_reference(cli, damaged, mv_reference)
    record("repairs")


@pytest.mark.parametrize("damaged", ["lost-CURRENT"], indirect=True)
def test_generate_refuses_a_lost_current_instead_of_relabelling(cli, damaged, mv_tree):
    r = cli(*_gen.gen_args(mv_tree, damaged))
    assert r.code == 1 and "CURRENT" in r.stderr and "manifest repair" in r.stderr, r.stderr
    assert len(_shards(damaged)) == 5  # nothing was taken for an orphan and deleted


@pytest.mark.parametrize("damaged", ["deleted-shard"], indirect=True)
def test_repair_without_the_original_options_says_what_is_left(cli, damaged, tmp_path):
    """The rows record the teacher and root, not its options: a root that moved is reported, exit 3."""
    rows = Manifest(damaged).read()[0]
    r = cli("manifest", "repair", damaged, "--root", tmp_path / "elsewhere")
    assert r.code == 1 and "elsewhere" in r.stderr  # --root must exist
    moved = tmp_path / "empty_tree"
    moved.mkdir()
    r = cli("manifest", "repair", damaged, "--root", moved)
    assert r.code == 3, (r.stdout, r.stderr)
    assert "left to relabel: 2 multiview samples" in r.stdout and str(moved) in r.stdout
    assert rows.num_rows == Manifest(damaged).read()[0].num_rows  # marked failed, not dropped
