"""``distill show``: panels from predictions + GT, from GT alone, and from a LABELS folder."""

from __future__ import annotations

import numpy as np

from distill.labels.kitti_png import read_image


def test_show_prediction_panel(cli, kitti_a, tmp_path):
    out = tmp_path / "p.png"
    r = cli("show", "--gt", kitti_a / "training", "--pred", kitti_a / "eval_case" / "pred", "--seq", "2",
            "--out", out)
    assert r.code == 0, r.stderr
    img = read_image(out)
    # 2 images + 3 × (GT, estimate, error) = 11 tiles → 6 rows of 2, each a 22-px title over 375 rows.
    assert img.shape == (6 * (22 + 375), 2 * 1242, 3)
    assert "D2 error" in r.stderr


def test_show_gt_only_and_bad_usage(cli, kitti_a, tmp_path):
    out = tmp_path / "g.png"
    r = cli("show", "--gt", kitti_a / "training", "--seq", "3", "--out", out, "--cols", "1")
    assert r.code == 0, r.stderr
    assert read_image(out).shape == (5 * 397, 1242, 3)
    assert cli("show", "--out", out).code == 2
    r = cli("show", "--gt", kitti_a / "training", "--seq", "9", "--out", out)
    assert r.code == 1 and "000009" in r.stderr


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
    img = read_image(out)
    assert img.shape == (3 * (22 + h), 2 * w, 3)
    assert img[22 + 5, 5].tolist() == [0, 0, 0]  # L1 is black (value 0)
    assert "D1 (opencv)" in r.stderr
    assert cli("show", "--labels", labels, "--id", "nope", "--out", out).code == 2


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
    img = read_image(out)
    assert img[22 + 5, 5].tolist() == [200, 200, 200] and img[22 + 5, w + 5].tolist() == [100, 100, 100]
