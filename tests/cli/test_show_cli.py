"""``distill show``: panels from predictions + GT, from GT alone, and from a LABELS folder."""

from __future__ import annotations

import numpy as np
import pytest

from distill.labels.kitti_png import read_image


def _description(png) -> str:
    from PIL import Image

    with Image.open(png) as im:
        return im.text["Description"]


def test_show_prediction_panel_titles_the_pairs_devkit_metrics(cli, kitti_a, tmp_path):
    from distill.metrics import evaluate_dirs

    out = tmp_path / "p.png"
    pred = kitti_a / "eval_case" / "pred"
    r = cli("show", "--gt", kitti_a / "training", "--pred", pred, "--seq", "2", "--out", out)
    assert r.code == 0, r.stderr
    want = evaluate_dirs(kitti_a / "training", pred, sequences=[2]).scores()  # % of this one image
    line = "  ·  ".join(f"{k} {want[k]:.2f} %" for k in ("D1-all", "D2-all", "Fl-all", "SF-all"))
    assert line in _description(out) and line in r.stderr
    assert read_image(out).shape[1] == 1800
    same = tmp_path / "root.png"
    assert cli("show", "--root", kitti_a, "--pred", pred, "--seq", "2", "--out", same).code == 0
    assert line in _description(same)


def test_show_gt_only_and_a_sequence_without_files(cli, kitti_a, tmp_path):
    out = tmp_path / "g.png"
    r = cli("show", "--gt", kitti_a / "training", "--seq", "3", "--out", out)
    assert r.code == 0, r.stderr
    assert "no devkit metrics" in _description(out)
    r = cli("show", "--gt", kitti_a / "training", "--seq", "9", "--out", out)
    assert r.code == 1 and "000009" in r.stderr


@pytest.mark.parametrize(("args", "names"), [
    ((), ("--labels", "--seq")),
    (("--labels", "L", "--id", "x", "--pred", "P"), ("--labels", "--pred")),
    (("--labels", "L", "--id", "x", "--seq", "2"), ("--labels", "--seq")),
    (("--labels", "L"), ("--labels", "--id")),
    (("--id", "x", "--gt", "G", "--seq", "2"), ("--id", "--labels")),
    (("--root", "R", "--gt", "G", "--seq", "2"), ("--root", "--gt")),
    (("--pred", "P"), ("--seq",)),
])
def test_show_refuses_contradictory_inputs_in_one_line(cli, tmp_path, args, names):
    r = cli("show", *args, "--out", tmp_path / "x.png")
    assert r.code == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr
    assert all(n in lines[0] for n in names), lines[0]
    assert not (tmp_path / "x.png").exists()


def test_show_from_labels(cli, tmp_path):
    from distill.labels.manifest import Manifest
    from distill.labels.schema import Labels
    from distill.labels.shard import ShardEntry, write_shard

    h, w = 24, 40
    d = np.tile(np.linspace(1, 60, w, dtype=np.float32), (h, 1))
    flow = np.zeros((h, w, 2), np.float32)
    flow[..., 0] = 3
    ones = np.ones((h, w), bool)
    lab = Labels(d1=d, d2=d, flow=flow, valid={"d1": ones, "d2": ones, "flow": ones})
    labels = tmp_path / "labels"
    (labels / "shards").mkdir(parents=True)
    imgs = {k: np.full((h, w, 3), 40 * i, np.uint8) for i, k in enumerate(("l1", "r1", "l2", "r2"))}
    info = write_shard(labels / "shards" / "s.h5", [ShardEntry("kitti15/multiview/000001_04", lab, imgs)])
    Manifest(labels).commit(
        [{"sample_id": "kitti15/multiview/000001_04", "split": "multiview", "seq": 1, "t": 4, "source": "opencv",
          "status": "ok", "shard": "shards/s.h5", "shard_index": 0, "height": h, "width": w}],
        {"shard": "shards/s.h5", "sha256": info.sha256, "bytes": info.bytes, "samples": 1, "codec": "x"},
    )
    out = tmp_path / "l.png"
    r = cli("show", "--labels", labels, "--id", "kitti15/multiview/000001_04", "--out", out)
    assert r.code == 0, r.stderr
    assert "no devkit metrics" in r.stderr  # a multiview pair has no GT
    assert "kitti15/multiview/000001_04 (opencv" in _description(out)
    r = cli("show", "--labels", labels, "--id", "nope", "--out", out)
    assert r.code == 2 and "nope" in r.stderr
    r = cli("show", "--labels", labels, "--id", "kitti15/multiview/000001_04", "--gt", tmp_path, "--out", out)
    assert r.code == 2 and "not a training pair" in r.stderr


def test_show_from_labels_reads_unstored_images_relative_to_the_recorded_root(cli, tmp_path):
    """A shard without stored images: L1/L2 come from the row's image paths, relative to its kitti_root (schema 3)."""
    from distill.labels.kitti_png import write_image
    from distill.labels.manifest import Manifest
    from distill.labels.schema import Labels
    from distill.labels.shard import ShardEntry, write_shard

    h, w = 24, 40
    d = np.full((h, w), 10.0, np.float32)
    ones = np.ones((h, w), bool)
    lab = Labels(d1=d, d2=d, flow=np.zeros((h, w, 2), np.float32), valid={"d1": ones, "d2": ones, "flow": ones})
    root = tmp_path / "kitti"
    (root / "mv").mkdir(parents=True)
    write_image(root / "mv" / "l1.png", np.full((h, w, 3), 200, np.uint8))
    write_image(root / "mv" / "l2.png", np.full((h, w, 3), 100, np.uint8))
    labels = tmp_path / "labels"
    (labels / "shards").mkdir(parents=True)
    sid = "kitti15/multiview/000001_04"
    info = write_shard(labels / "shards" / "s.h5", [ShardEntry(sid, lab)])
    Manifest(labels).commit(
        [{"sample_id": sid, "split": "multiview", "seq": 1, "t": 4, "source": "opencv", "status": "ok",
          "shard": "shards/s.h5", "shard_index": 0, "height": h, "width": w, "kitti_root": str(root),
          "l1": "mv/l1.png", "l2": "mv/l2.png"}],
        {"shard": "shards/s.h5", "sha256": info.sha256, "bytes": info.bytes, "samples": 1, "codec": "x"},
    )
    out = tmp_path / "l.png"
    r = cli("show", "--labels", labels, "--id", sid, "--out", out)
    assert r.code == 0, r.stderr
    from distill.viz.sample import sample_from_labels

    images = sample_from_labels(labels, sid).images
    assert sorted(images) == ["L1", "L2"]
    assert images["L1"][5, 5].tolist() == [200, 200, 200] and images["L2"][5, 5].tolist() == [100, 100, 100]
