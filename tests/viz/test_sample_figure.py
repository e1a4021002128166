"""The picture of one sample: its rows, colour bars, title metrics and the greys of missing GT and estimates."""

from __future__ import annotations

import numpy as np
import pytest

from distill.viz.colors import NO_ESTIMATE, NO_GT, painted
from distill.viz.sample import Quantity, Sample, pair_metrics, sample_from_files, sample_from_labels
from distill.viz.sample_figure import metrics_line, sample_figure

H, W = 12, 40


def _sample() -> Sample:
    rng = np.random.default_rng(0)
    gt_valid = np.ones((H, W), bool)
    gt_valid[:4] = False  # no GT in the top rows
    noc = gt_valid.copy()
    noc[:, :5] = False
    est_valid = np.ones((H, W), bool)
    est_valid[:, -3:] = False
    qs = []
    for name in ("D1", "D2", "Fl"):
        shape = (H, W, 2) if name == "Fl" else (H, W)
        gt = rng.uniform(1, 50, shape).astype(np.float32)
        est = gt + rng.choice([0.0, 10.0], shape, p=[0.8, 0.2]).astype(np.float32)
        qs.append(Quantity(name, gt, gt_valid, noc, est, est_valid))
    qs = tuple(qs)
    images = {k: np.full((H, W, 3), 50 * i, np.uint8) for i, k in enumerate(("L1", "R1", "L2", "R2"))}
    return Sample("synthetic", "label (x)", qs, images, pair_metrics(qs))


def _image(ax) -> np.ndarray:
    return np.asarray(ax.images[0].get_array())


def test_one_row_of_three_per_quantity_each_with_a_colour_bar_in_px():
    sample = _sample()
    drawn = sample_figure(sample)
    assert list(drawn.rows) == ["D1", "D2", "Fl"] and len(drawn.images) == 4
    for name, axes in drawn.rows.items():
        assert len(axes) == 3
        assert {ax.get_subplotspec().get_gridspec().ncols for ax in axes} == {3}
        assert len({id(ax.get_subplotspec().get_gridspec()) for ax in axes}) == 1  # one row of its own
        for ax in axes:
            assert ax.images, name
            label = drawn.colorbars[ax].ax.get_xlabel()
            assert "(px)" in label, label
        assert "disparity (px)" in drawn.colorbars[axes[0]].ax.get_xlabel() or name == "Fl"
        assert "flow magnitude (px)" in drawn.colorbars[axes[0]].ax.get_xlabel() or name != "Fl"
        assert drawn.colorbars[axes[2]].ax.get_xlabel().startswith("error (px)")
    # the error bar's ticks are the devkit's bins in px: 3 px × the log colour table's edges
    ticks = [float(t) for t in drawn.colorbars[drawn.rows["D1"][2]].get_ticks()]
    assert ticks == pytest.approx([0, 0.1875, 0.375, 0.75, 1.5, 3, 6, 12, 24, 48])


def test_title_holds_the_pairs_devkit_metrics():
    from distill.metrics import devkit_rates, evaluate_sample

    sample = _sample()
    d1, d2, fl = sample.quantities
    counts = evaluate_sample(
        {"disp_occ_0": (d1.gt, d1.gt_valid), "disp_noc_0": (d1.gt, d1.noc_valid), "disp_occ_1": (d2.gt, d2.gt_valid),
         "disp_noc_1": (d2.gt, d2.noc_valid), "flow_occ": (fl.gt, fl.gt_valid), "flow_noc": (fl.gt, fl.noc_valid)},
        {"disp_0": (d1.est, d1.est_valid), "disp_1": (d2.est, d2.est_valid), "flow": (fl.est, fl.est_valid)})
    want = {k: 100 * devkit_rates([counts[m]])["all"] for k, m in
            (("D1-all", "disp_occ_0"), ("D2-all", "disp_occ_1"), ("Fl-all", "flow_occ"), ("SF-all", "scene_flow_occ"))}
    assert sample.metrics == want
    drawn = sample_figure(sample)
    assert drawn.fig.get_suptitle() == drawn.title
    assert f"D1-all {want['D1-all']:.2f} %" in drawn.title and f"SF-all {want['SF-all']:.2f} %" in drawn.title
    assert metrics_line(want) in drawn.title
    assert 0 < want["D1-all"] < 100


def test_missing_gt_and_estimate_pixels_are_grey_and_named_in_the_legend():
    sample = _sample()
    drawn = sample_figure(sample)
    q = sample.quantities[0]
    gt_img, est_img, err_img = (_image(ax) for ax in drawn.rows["D1"])
    assert (gt_img[~q.gt_valid] == NO_GT).all() and not (gt_img[q.gt_valid] == NO_GT).all(axis=-1).any()
    assert (est_img[~q.est_valid] == NO_ESTIMATE).all()
    assert (err_img[~painted(q.gt_valid)] == NO_GT).all()
    assert (err_img[1:3] == NO_GT).all()  # rows 0..3 have no GT, row 3's block reaches row 2 only from row 4
    flow_gt = _image(drawn.rows["Fl"][0])
    assert (flow_gt[~q.gt_valid] == NO_GT).all()
    labels = [t.get_text() for legend in drawn.fig.legends for t in legend.get_texts()]
    assert labels[:2] == ["no GT", "no label (x)"]


def test_rows_without_gt_or_estimate_say_so():
    d = np.full((H, W), 5.0, np.float32)
    qs = (Quantity("D1", est=d), Quantity("D2"), Quantity("Fl", est=np.zeros((H, W, 2), np.float32)))
    drawn = sample_figure(Sample("t", "prediction", qs))
    assert drawn.images == ()
    gt_ax, est_ax, err_ax = drawn.rows["D1"]
    assert not gt_ax.images and "no GT" in gt_ax.texts[0].get_text()
    assert est_ax.images and est_ax in drawn.colorbars
    assert not err_ax.images and err_ax not in drawn.colorbars
    assert "no devkit metrics" in drawn.title


def test_sample_from_files_scores_the_pair_as_eval(kitti_a):
    from distill.metrics import evaluate_dirs

    pred = kitti_a / "eval_case" / "pred"
    sample = sample_from_files(kitti_a / "training", 2, pred)
    assert sorted(sample.images) == ["L1", "L2", "R1", "R2"]
    want = evaluate_dirs(kitti_a / "training", pred, sequences=[2]).scores()
    assert sample.metrics == {k: want[k] for k in ("D1-all", "D2-all", "Fl-all", "SF-all")}


def _training_labels(tmp_path, kitti_root):
    """A LABELS folder with one training row, 000002_10: the real GT with D1 off by 20 px in every other column."""
    from distill.labels.gt import read_gt_labels
    from distill.labels.manifest import Manifest
    from distill.labels.schema import Labels
    from distill.labels.shard import ShardEntry, write_shard
    from tests.conftest import KITTI_A

    gt_dir = KITTI_A / "training"
    gt = read_gt_labels({f: gt_dir / f / "000002_10.png" for f in ("disp_occ_0", "disp_occ_1", "flow_occ")})
    d1 = np.where(gt.valid["d1"], gt.d1, 0).astype(np.float32)
    d1[:, ::2] += 20.0
    lab = Labels(d1=d1, d2=np.where(gt.valid["d2"], gt.d2, 0).astype(np.float32),
                 flow=np.where(gt.valid["flow"][..., None], gt.flow, 0).astype(np.float32),
                 valid={"d1": np.ones_like(gt.valid["d1"]), "d2": gt.valid["d2"], "flow": gt.valid["flow"]})
    labels = tmp_path / "labels"
    (labels / "shards").mkdir(parents=True)
    sid = "kitti15/training/000002_10"
    info = write_shard(labels / "shards" / "s.h5", [ShardEntry(sid, lab)])
    h, w = d1.shape
    Manifest(labels).commit(
        [{"sample_id": sid, "split": "training", "seq": 2, "t": 10, "source": "opencv", "status": "ok",
          "shard": "shards/s.h5", "shard_index": 0, "height": h, "width": w, "kitti_root": str(kitti_root),
          "l1": "training/image_2/000002_10.png"}],
        {"shard": "shards/s.h5", "sha256": info.sha256, "bytes": info.bytes, "samples": 1, "codec": "x"},
    )
    return labels, sid


def test_sample_from_labels_against_the_trees_gt(kitti_a, tmp_path):
    """A training row's proxies are scored against the GT of the tree it was labelled from, or of --gt."""
    labels, sid = _training_labels(tmp_path, kitti_a)
    sample = sample_from_labels(labels, sid)
    assert sample.quantities[0].gt is not None and sorted(sample.images) == ["L1"]
    assert sample.metrics["D2-all"] == 0.0 and sample.metrics["Fl-all"] == 0.0
    assert sample.metrics == pair_metrics(sample.quantities)
    assert 40 < sample.metrics["D1-all"] < 60
    assert sample_from_labels(labels, sid, kitti_a / "training").metrics == sample.metrics


def test_sample_from_labels_of_a_tree_without_gt_says_so(tmp_path):
    labels, sid = _training_labels(tmp_path, tmp_path / "moved")
    sample = sample_from_labels(labels, sid)
    assert sample.metrics == {} and all(q.gt is None and q.est is not None for q in sample.quantities)
    assert "holds no training split" in sample.notes[0]
    assert sample.notes[0] in sample_figure(sample).title
