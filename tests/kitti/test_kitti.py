"""KITTI discovery: the real samples, every layout, a tree full of defects, sequence ranges, CLI exit codes."""

from __future__ import annotations

import json
import shutil

import pytest

from distill.kitti import discover, list_samples, parse_sequences
from distill.labels.errors import ConfigError, DataError
from tests.kitti.kitti_trees import CALIB, GT6, H, W, gt_file, image, multiview_split, scene_flow_split


def test_discover_real_samples(kitti_a):
    d = discover(kitti_a)
    assert d.layout == "unpacked" and list(d.splits) == ["training"]
    samples = d.splits["training"]
    assert [s.sample_id for s in samples] == ["kitti15/training/000002_10", "kitti15/training/000003_10"]
    for s in samples:
        assert s.problems == () and s.size == (1242, 375) and (s.seq, s.t) == (int(s.sample_id[-9:-3]), 10)
        assert sorted(s.gt) == sorted(GT6) and "obj_map" not in s.gt
        assert s.l1.name == f"{s.seq:06d}_10.png" and s.l2.name == f"{s.seq:06d}_11.png"
        assert s.r1.parent.name == "image_3" and s.calib.name == f"{s.seq:06d}.txt"
    assert d.problems == ()
    assert any("eval_case/" in line for line in d.info)  # a folder beside training/ is reported, not scanned


def test_cli_splits_json_on_real_samples(cli, kitti_a):
    r = cli("splits", "--root", kitti_a, "--json")
    assert r.code == 0, r.stderr
    out = json.loads(r.stdout)
    tr = out["splits"]["training"]
    assert tr["samples"] == 2 and tr["usable"] == 2 and tr["sequences"] == [2, 3]
    assert tr["gt_folders"] == {g: 2 for g in GT6} and tr["gt_absent"] == ["obj_map"]
    assert tr["sizes"] == {"1242x375": 2} and tr["problems"] == [] and out["problems"] == []
    assert [i["sample_id"][-9:] for i in tr["items"]] == ["000002_10", "000003_10"]


def test_cli_splits_table(cli, kitti_a):
    r = cli("splits", "--root", kitti_a)
    assert r.code == 0 and "training" in r.stdout and "1242×375" in r.stdout and "no problems" in r.stdout


def test_zip_layout_with_calib_folder(tmp_path):
    scene_flow_split(tmp_path / "data_scene_flow" / "training", seqs=(0, 1, 2))
    scene_flow_split(tmp_path / "data_scene_flow" / "testing", seqs=(0, 1), gt=())
    multiview_split(tmp_path / "data_scene_flow_multiview" / "training", seqs=(0, 1))
    multiview_split(tmp_path / "data_scene_flow_multiview" / "testing", seqs=(5,))
    for part, seqs in (("training", (0, 1, 2)), ("testing", (0, 1, 5))):
        c = tmp_path / "data_scene_flow_calib" / part / "calib_cam_to_cam"
        c.mkdir(parents=True)
        for seq in seqs:
            (c / f"{seq:06d}.txt").write_text(CALIB)
    d = discover(tmp_path)
    assert d.layout == "kitti-zips" and list(d.splits) == ["training", "testing", "multiview", "multiview-testing"]
    assert [len(v) for v in d.splits.values()] == [3, 2, 40, 20]
    assert d.problems == () and not d.unusable
    mv = d.splits["multiview"]
    assert [s.t for s in mv[:20]] == list(range(20)) and mv[19].l2.name == "000000_20.png"
    assert mv[3].sample_id == "kitti15/multiview/000000_03" and mv[3].gt == {}
    assert all(s.calib is not None and s.calib.parent.parent.parent.name == "data_scene_flow_calib"
               for v in d.splits.values() for s in v)
    assert all(s.gt == {} for s in d.splits["testing"]) and all(len(s.gt) == 6 for s in d.splits["training"])
    assert all(s.size == (W, H) for v in d.splits.values() for s in v)


def test_zip_layout_without_calib_and_multiview_only(tmp_path):
    multiview_split(tmp_path / "data_scene_flow_multiview" / "training", seqs=(3,))
    d = discover(tmp_path)
    assert list(d.splits) == ["multiview"] and len(d.splits["multiview"]) == 20
    assert all(s.calib is None for s in d.splits["multiview"]) and d.problems == ()
    assert any("no calib_cam_to_cam" in i for i in d.info)


def test_unpacked_multiview_frames(tmp_path):
    # image_2 holding 00..20 and no GT: a multiview unpack, not a training split.
    multiview_split(tmp_path / "training", seqs=(0,))
    d = discover(tmp_path)
    assert list(d.splits) == ["multiview"] and len(d.splits["multiview"]) == 20 and d.problems == ()
    # ...with GT folders it is both: the 10->11 pair with GT, and the 20 multiview pairs.
    for g in GT6:
        gt_file(tmp_path / "training" / g / "000000_10.png", g)
    d = discover(tmp_path)
    assert list(d.splits) == ["training", "multiview"] and d.problems == ()
    assert [s.t for s in d.splits["training"]] == [10] and len(d.splits["training"][0].gt) == 6
    assert all(s.gt == {} for s in d.splits["multiview"])


def test_unpacked_testing_and_calib_inside(tmp_path):
    scene_flow_split(tmp_path / "training", seqs=(4,), calib=True)
    scene_flow_split(tmp_path / "testing", seqs=(4, 9), gt=())
    d = discover(tmp_path)
    assert list(d.splits) == ["training", "testing"] and d.problems == ()
    assert d.splits["training"][0].calib == tmp_path.resolve() / "training/calib_cam_to_cam/000004.txt"
    assert [s.calib for s in d.splits["testing"]] == [None, None]


def test_synthetic_gt_attached_to_multiview(tmp_path):
    multiview_split(tmp_path / "data_scene_flow_multiview" / "training", seqs=(0,))
    side = tmp_path / "synthetic_gt_multiview" / "training"
    for g in ("disp_occ_0", "flow_occ"):
        for t in range(20):
            if (g, t) != ("flow_occ", 13):
                gt_file(side / g / f"000000_{t:02d}.png", g)
    mv = discover(tmp_path).splits["multiview"]
    assert sorted(mv[5].gt) == ["disp_occ_0", "flow_occ"] and mv[5].gt["flow_occ"].name == "000000_05.png"
    assert mv[5].problems == ()
    assert [s.t for s in mv if s.problems] == [13]
    assert "synthetic_gt_multiview/training/flow_occ/000000_13.png: missing" in mv[13].problems[0]


def _by_seq(d, split="training"):
    return {s.seq: s.problems for s in d.splits[split]}


def test_defects_reported_on_the_right_sample(tmp_path, cli):
    tr = scene_flow_split(tmp_path / "training", seqs=range(10))
    (tr / "image_3" / "000001_10.png").unlink()                                   # missing right image
    image(tr / "image_3" / "000002_11.png", w=W + 1)                               # size mismatch
    (tr / "image_2" / "000003_11.png").write_bytes(b"")                            # zero bytes
    p = tr / "image_2" / "000004_10.png"
    p.write_bytes(p.read_bytes()[:-20])                                            # truncated
    (tr / "image_3" / "000005_10.png").write_bytes(b"\xff\xd8\xff\xe0" + bytes(60))  # a JPEG's bytes
    (tr / "image_2" / "000006_10.jpg").write_bytes(b"x")                           # stray beside sample 6
    (tr / "image_2" / "notes.txt").write_text("x")                                 # stray, no sample
    (tr / "flow_occ" / "000007_10.png").unlink()                                   # missing GT file
    image(tr / "disp_occ_0" / "000008_10.png")                                     # 8-bit RGB as disparity
    d = discover(tmp_path)
    probs = _by_seq(d)
    assert probs[0] == () and probs[9] == ()
    assert probs[1] == ("training/image_3/000001_10.png: missing",)
    assert len(probs[2]) == 1 and "image_3/000002_11.png: size 25×8 differs from" in probs[2][0]
    assert probs[3] == ("training/image_2/000003_11.png: file is empty (0 bytes)",)
    assert len(probs[4]) == 1 and probs[4][0].startswith("training/image_2/000004_10.png: PNG is truncated")
    assert probs[5] == ("training/image_3/000005_10.png: not a PNG file (bad signature)",)
    assert len(probs[6]) == 1 and probs[6][0].startswith("training/image_2/000006_10.jpg: stray name")
    assert probs[7] == ("training/flow_occ/000007_10.png: missing",)
    assert probs[8] == ("training/disp_occ_0/000008_10.png: expected a 16-bit gray PNG, found a 8-bit RGB PNG",)
    assert d.split_problems["training"] == ["training/image_2/notes.txt: stray name (expected NNNNNN_FF.png)"]
    s4 = next(s for s in d.splits["training"] if s.seq == 4)
    assert s4.size is None  # l1 is the broken file
    assert next(s for s in d.splits["training"] if s.seq == 2).size == (W, H)
    r = cli("splits", "--root", tmp_path, "--json")
    assert r.code == 3
    out = json.loads(r.stdout)
    assert out["unusable"] == 8 and out["splits"]["training"]["usable"] == 2
    assert "kitti15/training/000001_10: training/image_3/000001_10.png: missing" in out["problems"]
    table = cli("splits", "--root", tmp_path)
    assert table.code == 3 and "000005_10.png: not a PNG file" in table.stdout


def test_missing_gt_folder_and_image_folder(tmp_path, cli):
    tr = scene_flow_split(tmp_path / "training", seqs=(0, 1))
    shutil.rmtree(tr / "flow_noc")
    d = discover(tmp_path)
    assert d.split_problems["training"] == ["training/flow_noc/: GT folder missing"]
    for s in d.splits["training"]:
        assert s.problems == (f"training/flow_noc/{s.seq:06d}_10.png: missing (no flow_noc/ folder)",)
        assert "flow_noc" not in s.gt and len(s.gt) == 5
    shutil.rmtree(tr / "image_3")
    d = discover(tmp_path)
    assert "training/image_3/: folder missing" in d.split_problems["training"]
    assert all(any("image_3/" in p and "missing (no image_3/ folder)" in p for p in s.problems)
               for s in d.splits["training"])
    assert cli("splits", "--root", tmp_path).code == 3


def test_multiview_missing_frames_named(tmp_path, cli):
    mv = multiview_split(tmp_path / "data_scene_flow_multiview" / "training", seqs=(0, 1))
    (mv / "image_2" / "000001_07.png").unlink()
    (mv / "image_3" / "000001_07.png").unlink()
    (mv / "image_3" / "000001_20.png").unlink()
    (mv / "image_2" / "000000_21.png").write_bytes(b"")  # frame 21 does not exist in KITTI
    d = discover(tmp_path)
    bad = {(s.seq, s.t): s.problems for s in d.splits["multiview"] if s.problems}
    assert sorted(bad) == [(1, 6), (1, 7), (1, 19)]
    assert bad[(1, 6)] == ("data_scene_flow_multiview/training/image_2/000001_07.png: missing",
                           "data_scene_flow_multiview/training/image_3/000001_07.png: missing")
    sp = d.split_problems["multiview"]
    assert "sequence 000001 is missing frames: image_2 07; image_3 07, 20" in sp
    assert any("image_2/000000_21.png: stray name (frame 21" in p for p in sp)
    assert cli("splits", "--root", tmp_path).code == 3


def test_list_samples(tmp_path):
    tr = scene_flow_split(tmp_path / "training", seqs=range(5))
    (tr / "image_3" / "000003_11.png").unlink()
    assert [s.seq for s in list_samples(tmp_path, "training")] == [0, 1, 2, 4]
    assert [s.seq for s in list_samples(tmp_path, "training", usable_only=False)] == [0, 1, 2, 3, 4]
    assert [s.seq for s in list_samples(tmp_path, "training", parse_sequences("1-3,9"))] == [1, 2]
    with pytest.raises(ConfigError, match="unknown split 'train'"):
        list_samples(tmp_path, "train")
    with pytest.raises(DataError, match="holds no multiview split"):
        list_samples(tmp_path, "multiview")
    with pytest.raises(DataError, match="no KITTI split found"):
        discover(tmp_path / "training" / "image_2")


@pytest.mark.parametrize(("text", "want"), [
    ("0-159", tuple(range(160))), ("160-199", tuple(range(160, 200))), ("1,4,7-9", (1, 4, 7, 8, 9)),
    ("5", (5,)), (" 3 , 1-2 ,3", (1, 2, 3)), ("0-0", (0,)),
])
def test_parse_sequences(text, want):
    assert parse_sequences(text) == want


@pytest.mark.parametrize("text", ["", " ", "a", "1-", "-3", "5-2", "1,,2", "1-2-3", "1.5", "0-1000000", "1;2"])
def test_parse_sequences_malformed(text):
    with pytest.raises(ConfigError, match="--sequences"):
        parse_sequences(text)


def _command_paths():
    import typer

    from distill.cli import app

    group = typer.main.get_command(app)
    for name, cmd in sorted(group.commands.items()):
        yield (name,)
        for sub in sorted(getattr(cmd, "commands", {}) or {}):
            yield (name, sub)


def test_help_of_every_command(cli):
    r = cli("--help")
    assert r.code == 0 and "Exit codes" in r.stdout and "splits" in r.stdout
    paths = list(_command_paths())
    assert ("splits",) in paths
    for path in paths:
        r = cli(*path, "--help")
        assert r.code == 0 and "Usage" in r.stdout, (path, r.stdout, r.stderr)


def test_exit_codes(cli, tmp_path):
    r = cli("nosuchcmd")
    assert r.code == 2 and "nosuchcmd" in r.stderr
    assert cli("splits").code == 2  # --root is required
    r = cli("splits", "--root", tmp_path / "nowhere")
    assert r.code == 1 and r.stderr.startswith(f"error: {tmp_path / 'nowhere'}: ")
    (tmp_path / "training" / "image_2").mkdir(parents=True)  # a split with no samples at all
    assert cli("splits", "--root", tmp_path).code == 3


def test_garbage_calibration_is_a_split_problem(tmp_path, cli):
    """A calib_cam_to_cam file is parsed at discovery: garbage is reported by `splits` and the sequence's calib is
    None, as for a missing file (the pairs stay usable: nothing reads the calibration to label or train)."""
    scene_flow_split(tmp_path / "training", seqs=(0, 1), calib=True)
    (tmp_path / "training/calib_cam_to_cam/000001.txt").write_text("P_rect_02: nan 0 0 0 0 1 0 0 0 0 1 0\n")
    d = discover(tmp_path)
    assert d.splits["training"][0].calib is not None and d.splits["training"][1].calib is None
    assert any("000001.txt" in p and "P_rect_02" in p for p in d.split_problems["training"])
    r = cli("splits", "--root", tmp_path)
    assert r.code == 0 and "000001.txt: P_rect_02 holds a NaN" in r.stdout.replace("\n", "")
