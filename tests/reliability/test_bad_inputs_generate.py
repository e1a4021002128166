"""Bad input files under `distill generate`: a clear message naming the file, exit 3 (finished with failed
samples), the bad sample recorded as failed, and the labels of an earlier run (sequence 0) untouched."""

from __future__ import annotations

import hashlib

import cv2
import numpy as np
import pytest

from distill.generate.inspect import verify
from distill.labels import faults
from distill.labels.kitti_png import read_image, write_disp_png, write_image
from distill.labels.manifest import inside
from distill.labels.store import LabelStore
from tests.generate._tree import make_multiview
from tests.kitti.kitti_trees import scene_flow_split
from tests.reliability.figures import record

DET = "tests.teachers._teacher:DetTeacher"
MV = "data_scene_flow_multiview/training"


def _gen(cli, root, out, *extra, teacher=DET, split="multiview"):
    return cli("generate", "--root", root, "--split", split, "--teacher", teacher, "--out", out, "--workers", "0",
               "--shard-size", "2", *extra)


def earlier(out) -> dict:
    """Rows of every ok sample and the sha256 of every shard file: what a later bad run must not change."""
    store = LabelStore(out)
    rows = {r["sample_id"]: r for r in store.table().to_pylist()}
    shas = {rel: hashlib.sha256(inside(out, rel).read_bytes()).hexdigest() for rel in {r["shard"] for r in
                                                                                       rows.values()}}
    return {"rows": rows, "shards": shas}


def assert_kept(before: dict, out) -> None:
    now = earlier(out)
    for sid, row in before["rows"].items():
        assert now["rows"].get(sid) == row, f"{sid}: earlier row changed or lost"
    for rel, sha in before["shards"].items():
        assert now["shards"].get(rel) == sha, f"{rel}: earlier shard changed or lost"


@pytest.fixture
def mv(cli, tmp_path):
    """A multiview tree (2 sequences, frames 00-02) with sequence 0 labelled already."""
    root = make_multiview(tmp_path / "kitti", seqs=2, frames=3, w=48, h=32, seed=3)
    out = tmp_path / "labels"
    r = _gen(cli, root, out, "--sequences", "0")
    assert r.code == 0, r.stderr
    return root, out, earlier(out)


def _refused(cli, mv, rel_file: str, bad_ids: set[str], words: str) -> None:
    root, out, before = mv
    r = _gen(cli, root, out)
    assert r.code == 3, (r.code, r.stdout, r.stderr)
    assert rel_file in r.stderr and words in r.stderr, r.stderr
    store = LabelStore(out)
    failed = set(store.ids(status="failed"))
    assert failed == bad_ids, failed
    for sid in bad_ids:
        assert rel_file in store.row(sid)["error"]
    assert len(store.ids()) == 4 - len(bad_ids)  # the good samples of sequence 1 were labelled anyway
    assert_kept(before, out)
    assert verify(out)["ok"]
    record("bad_inputs")


def test_missing_right_image(cli, mv):
    rel = f"{MV}/image_3/000001_01.png"
    (mv[0] / rel).unlink()
    _refused(cli, mv, rel, {"kitti15/multiview/000001_00", "kitti15/multiview/000001_01"}, "missing")


def test_truncated_png(cli, mv):
    rel = f"{MV}/image_2/000001_00.png"
    p = mv[0] / rel
    p.write_bytes(p.read_bytes()[:200])
    _refused(cli, mv, rel, {"kitti15/multiview/000001_00"}, "truncated")


def test_zero_byte_png(cli, mv):
    rel = f"{MV}/image_3/000001_02.png"
    (mv[0] / rel).write_bytes(b"")
    _refused(cli, mv, rel, {"kitti15/multiview/000001_01"}, "0 bytes")


def test_wrong_channel_count(cli, mv):
    rel = f"{MV}/image_2/000001_01.png"
    p = mv[0] / rel
    assert cv2.imwrite(str(p), read_image(p)[..., 0])  # 1-channel gray where 8-bit colour is required
    _refused(cli, mv, rel, {"kitti15/multiview/000001_00", "kitti15/multiview/000001_01"}, "gray")


def test_left_right_size_mismatch(cli, mv):
    rel = f"{MV}/image_3/000001_00.png"
    write_image(mv[0] / rel, np.zeros((32, 40, 3), np.uint8))
    _refused(cli, mv, rel, {"kitti15/multiview/000001_00"}, "differs")


def test_multiview_sequence_missing_frames(cli, mv):
    """Frame 01 of sequence 1 is gone in both cameras: `splits` reports the gap (exit 3), generate fails both
    pairs that need it and keeps everything else."""
    for cam in ("image_2", "image_3"):
        (mv[0] / f"{MV}/{cam}/000001_01.png").unlink()
    r = cli("splits", "--root", mv[0])
    assert r.code == 3 and "sequence 000001 is missing frames: image_2 01" in r.stdout.replace("\n  ", " "), r.stdout
    _refused(cli, mv, f"{MV}/image_2/000001_01.png", {"kitti15/multiview/000001_00", "kitti15/multiview/000001_01"},
             "missing")


def test_8bit_where_16bit_required(cli, tmp_path):
    """A GT disparity PNG saved as 8-bit: refused naming the file; the other sequences' GT is imported."""
    split = scene_flow_split(tmp_path / "kitti" / "data_scene_flow" / "training", seqs=(0, 1))
    out = tmp_path / "gt"
    r = _gen(cli, tmp_path / "kitti", out, "--sequences", "0", teacher="gt", split="training")
    assert r.code == 0, r.stderr
    before = earlier(out)
    bad = split / "disp_occ_0" / "000001_10.png"
    assert cv2.imwrite(str(bad), np.full((8, 24), 7, np.uint8))
    r = _gen(cli, tmp_path / "kitti", out, teacher="gt", split="training")
    assert r.code == 3 and "disp_occ_0/000001_10.png" in r.stderr and "16-bit" in r.stderr, r.stderr
    assert LabelStore(out).ids(status="failed") == ["kitti15/training/000001_10"]
    assert_kept(before, out)
    write_disp_png(bad, np.full((8, 24), 7.5, np.float32))  # fixed: the next run imports it
    assert _gen(cli, tmp_path / "kitti", out, teacher="gt", split="training").code == 0
    record("bad_inputs")


def test_nan_or_inf_from_a_teacher(cli, mv):
    root, out, before = mv
    out2 = out.parent / "labels_nan"
    r = _gen(cli, root, out2, teacher="tests.reliability._teacher:NaNTeacher")
    assert r.code == 3, r.stderr
    assert "NaN/inf values on pixels marked valid" in r.stderr
    store = LabelStore(out2)
    assert len(store.ids(status="failed")) == 4 and not store.ids() and store.shards().num_rows == 0
    assert not list((out2 / "shards").rglob("*.h5")) if (out2 / "shards").exists() else True
    record("bad_inputs")


def test_disk_full_during_shard_write(cli, mv, monkeypatch):
    """ENOSPC in the middle of a shard write: the run ends with one line naming the shard (exit 1), no partial
    shard is kept or referenced, no sample is marked failed, the earlier labels are untouched, and the next run
    labels the rest."""
    root, out, before = mv
    monkeypatch.setattr(faults, "_hits", {})
    monkeypatch.setenv(faults.ENV, "shard-write@2=enospc")
    r = _gen(cli, root, out)
    assert r.code == 1, r.stderr
    assert r.stderr.count("error:") == 1 and "No space left on device (ENOSPC)" in r.stderr, r.stderr
    assert "shards/multiview/" in r.stderr, r.stderr
    assert not [p for p in (out / "shards").rglob("*") if ".tmp-" in p.name]
    store = LabelStore(out)
    assert not store.ids(status="failed")
    assert_kept(before, out)
    assert verify(out)["ok"]
    monkeypatch.delenv(faults.ENV)
    assert _gen(cli, root, out).code == 0 and len(LabelStore(out).ids()) == 4
    record("bad_inputs")


def test_unknown_split_and_unknown_teacher(cli, mv):
    root, out, before = mv
    r = _gen(cli, root, out, split="multiveiw")
    assert r.code == 2 and "'--split'" in r.stderr and "'multiveiw' is not one of" in r.stderr, r.stderr
    r = _gen(cli, root, out, teacher="opencvv")
    assert r.code == 2 and "unknown teacher 'opencvv'" in r.stderr, r.stderr
    assert_kept(before, out)
    record("bad_inputs", 2)
