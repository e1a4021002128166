"""distill generate: round trip, resume, no-op re-run, refused config, failures retried, dry run, GT, verify."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from distill.labels.kitti_png import read_disp_png, read_flow_png, read_image, write_image
from distill.labels.store import LabelStore
from distill.labels.tree import image_path
from tests.generate._tree import make_multiview
from tests.teachers._teacher import FAIL_MARK, DetTeacher

DET = "tests.teachers._teacher:DetTeacher"


def _gen(cli, root, out, *extra):
    return cli("generate", "--root", root, "--split", "multiview", "--teacher", DET, "--out", out,
               "--workers", "0", "--shard-size", "3", *extra)


def _digest(folder):
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(folder)).encode() + p.read_bytes())
    return h.hexdigest()


@pytest.fixture
def tree(tmp_path):
    return make_multiview(tmp_path / "kitti", seqs=2, frames=3)


def test_round_trip_resume_and_noop(cli, tree, tmp_path):
    out = tmp_path / "labels"
    r = _gen(cli, tree, out, "--sequences", "0")
    assert r.code == 0, r.stderr
    r = _gen(cli, tree, out)  # resume: only sequence 1 is new
    assert r.code == 0, r.stderr
    store = LabelStore(out)
    ids = store.ids()
    assert len(ids) == len(set(ids)) == 4
    assert store.table(sequences=[0]).column("attempt").to_pylist() == [1, 1]
    row = store.row("kitti15/multiview/000001_01")
    assert row["l1"] == "data_scene_flow_multiview/training/image_2/000001_01.png"  # relative to the root
    assert row["kitti_root"] == str(tree.resolve()) and row["device"] == "cpu"
    ims = [read_image(image_path(row, k))[None] for k in ("l1", "r1", "l2", "r2")]
    ref = DetTeacher().predict(*ims)[0]
    lab = store.read("kitti15/multiview/000001_01")
    for c in ("d1", "d2"):
        v = ref.valid[c]
        assert np.array_equal(lab.valid[c], v)
        assert np.abs(lab.get(c)[v] - ref.get(c)[v]).max() <= 1 / 512 + 1e-5
    assert np.abs(lab.flow - ref.flow)[ref.valid["flow"]].max() <= 1 / 128 + 1e-5
    assert row["source"] == "det" and row["teacher_version"] == "1" and row["config_hash"]
    assert row["valid_d1"] == pytest.approx(float(ref.valid["d1"].mean()))
    before = _digest(out)
    r = _gen(cli, tree, out)
    assert r.code == 0 and "nothing to do" in r.stdout
    assert _digest(out) == before
    assert cli("manifest", "verify", out).code == 0


def test_other_config_refused_unless_overwrite(cli, tree, tmp_path):
    out = tmp_path / "labels"
    assert _gen(cli, tree, out).code == 0
    r = _gen(cli, tree, out, "--teacher-option", "scale=2.0")
    assert r.code == 2 and "another configuration" in r.stderr
    r = _gen(cli, tree, out, "--teacher-option", "scale=2.0", "--overwrite")
    assert r.code == 0, r.stderr
    store = LabelStore(out)
    assert len(store.ids()) == 4 and len({r["config_hash"] for r in store.table().to_pylist()}) == 1
    assert len(list((out / "shards").rglob("*.h5"))) == store.shards().num_rows
    assert cli("manifest", "verify", out).code == 0


def test_failed_sample_recorded_and_retried(cli, tree, tmp_path):
    out = tmp_path / "labels"
    bad = tree / "data_scene_flow_multiview/training/image_2/000001_00.png"
    img = read_image(bad)
    marked = img.copy()
    marked[0, 0] = FAIL_MARK
    write_image(bad, marked)
    r = _gen(cli, tree, out)
    assert r.code == 3, r.stderr
    store = LabelStore(out)
    failed = store.table(status="failed").to_pylist()
    assert [f["sample_id"] for f in failed] == ["kitti15/multiview/000001_00"]
    assert "deterministic failure" in failed[0]["error"]
    assert len(store.ids()) == 3
    write_image(bad, img)
    r = _gen(cli, tree, out)
    assert r.code == 0, r.stderr
    store = LabelStore(out)
    assert len(store.ids()) == 4 and store.row("kitti15/multiview/000001_00")["attempt"] == 2


def test_dry_run_writes_nothing(cli, tree, tmp_path):
    out = tmp_path / "labels"
    r = _gen(cli, tree, out, "--dry-run", "--json")
    assert r.code == 0, r.stderr
    assert '"to_do": 4' in r.stdout and '"shards": 2' in r.stdout
    assert not out.exists()


def test_verify_detects_missing_and_flipped_shards(cli, tree, tmp_path):
    out = tmp_path / "labels"
    assert _gen(cli, tree, out).code == 0
    shards = sorted((out / "shards").rglob("*.h5"))
    data = bytearray(shards[0].read_bytes())
    data[len(data) // 2] ^= 0xFF
    shards[0].write_bytes(bytes(data))
    shards[1].unlink()
    r = cli("manifest", "verify", out, "--json")
    assert r.code == 1
    assert "sha256 differs" in r.stdout and "missing" in r.stdout


def test_gt_import_on_real_kitti(cli, kitti_a, tmp_path):
    out = tmp_path / "gt"
    r = cli("generate", "--root", kitti_a, "--split", "training", "--teacher", "gt", "--out", out, "--workers", "0")
    assert r.code == 0, r.stderr
    store = LabelStore(out)
    assert store.ids(source="gt") == ["kitti15/training/000002_10", "kitti15/training/000003_10"]
    lab = store.read("kitti15/training/000002_10")
    d, v = read_disp_png(kitti_a / "training/disp_occ_0/000002_10.png")
    assert np.array_equal(lab.d1, d) and np.array_equal(lab.valid["d1"], v)  # lossless for KITTI PNG values
    f, fv = read_flow_png(kitti_a / "training/flow_occ/000002_10.png")
    assert np.array_equal(lab.flow[fv], f[fv]) and np.array_equal(lab.valid["flow"], fv)
    noc = read_disp_png(kitti_a / "training/disp_noc_1/000002_10.png")[1]
    assert np.array_equal(lab.extras["noc_d2"], noc)


def test_generate_with_dask_two_workers_and_cuda_refused(cli, tree, tmp_path):
    out = tmp_path / "labels"
    r = cli("generate", "--root", tree, "--split", "multiview", "--teacher", DET, "--out", out, "--workers", "2",
            "--shard-size", "1")
    assert r.code == 0, r.stderr
    assert len(LabelStore(out).ids()) == 4
    r = cli("generate", "--root", tree, "--split", "multiview", "--teacher", DET, "--out", tmp_path / "c",
            "--workers", "1", "--device", "cuda")
    import torch

    if not torch.cuda.is_available():
        assert r.code == 2 and "no CUDA device" in r.stderr


def test_lock_refuses_a_second_writer(cli, tree, tmp_path):
    from distill.labels.lock import LabelsLock

    out = tmp_path / "labels"
    with LabelsLock(out):
        r = _gen(cli, tree, out)
    assert r.code == 1 and "locked by another distill process (pid" in r.stderr
    assert _gen(cli, tree, out).code == 0


def test_quality_scores_teacher_labels_against_kitti_gt(cli, kitti_a, tmp_path):
    out = tmp_path / "q"
    r = cli("generate", "--root", kitti_a, "--split", "training", "--teacher", DET, "--out", out, "--workers", "0")
    assert r.code == 0, r.stderr
    r = cli("manifest", "quality", out, "--json")
    assert r.code == 0, r.stderr
    import json

    q = json.loads(r.stdout)
    assert q["scored"] == {"det": 2}
    metrics = {x["metric"]: x for x in q["results"]}
    assert {"disp_occ_0", "disp_noc_1", "flow_occ", "scene_flow_occ"} <= set(metrics)
    # the deterministic teacher is not a stereo matcher: most pixels are outliers, but the rates are real
    assert 0.5 < metrics["disp_occ_0"]["all"] <= 1.0 and metrics["disp_occ_0"]["density"] > 0.9
    table = cli("manifest", "quality", out)  # the table: the same rates in %, with the sign
    assert table.code == 0 and "outlier rates in %" in table.stdout
    for key in ("all", "density"):
        assert f"{100 * metrics['disp_occ_0'][key]:.2f} %" in table.stdout


def test_consecutive_samples_decode_each_frame_once(tree, monkeypatch):
    """Sample t reads frames t, t+1; sample t+1 reuses t+1: 3 frames of a sequence = 6 decodes, not 8."""
    import distill.generate.worker as worker
    from distill.generate.plan import SampleTask

    calls = []
    monkeypatch.setattr(worker, "read_image", lambda p: calls.append(p) or read_image(p))
    d = tree / "data_scene_flow_multiview" / "training"
    cache = worker._ImageCache()
    samples = [SampleTask(f"s{t}", "multiview", 0, t, *(str(d / c / f"000000_{t + k:02d}.png") for k in (0, 1)
                                                        for c in ("image_2", "image_3")), gt={}, inputs="{}")
               for t in (0, 1)]
    first, second = (cache.read(s) for s in samples)
    assert len(calls) == len(set(calls)) == 6
    assert second["l1"] is first["l2"] and second["r1"] is first["r2"]
    assert np.array_equal(second["l2"], read_image(samples[1].l2))
