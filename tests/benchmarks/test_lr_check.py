"""benchmarks/lr_check.py's probes: their masks are the synthetic GT's own, their label changes what they say."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from benchmarks.lr_check import in_region, lidar_region, pair_items, within
from distill.kitti import list_samples
from distill.synth import SynthConfig, generate_tree
from manifests.kitti_png import read_disp_png, read_flow_png
from students.data import StoreItem, gt_labels

# a LiDAR of 30 m reach, so that the depth cut removes pixels below the top rows too
CFG = SynthConfig(sequences=1, width=192, height=64, seed=11, frames=12, lidar_range=30.0)


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    return generate_tree(tmp_path_factory.mktemp("synth"), CFG)


def test_region_of_the_dense_gt_is_the_sparse_gt(tree):
    """dense-gt,region,pair10 trains on the GT row's labels: the region cut from pair 10→11's dense GT is
    data_scene_flow/training's sparse GT, pixel for pixel and value for value."""
    dense = gt_labels(next(s for s in list_samples(tree, "multiview", usable_only=False)
                             if s.sample_id.endswith("000000_10")).gt)
    sparse = list_samples(tree, "training", usable_only=False)[0].gt
    region = lidar_region(dense.d1, CFG)
    top = int(round(CFG.lidar_top * CFG.height))
    assert not region[:top].any() and 0.2 < region[top:].mean() < 0.95  # the top rows and far pixels are cut
    cut = in_region(dense, CFG)
    for c, name, read in (("d1", "disp_occ_0", read_disp_png), ("d2", "disp_occ_1", read_disp_png),
                          ("flow", "flow_occ", read_flow_png)):
        value, valid = read(sparse[name])
        np.testing.assert_array_equal(cut.valid[c], valid)
        np.testing.assert_array_equal(cut.get(c)[valid], value[valid])


def test_within_drops_only_what_is_off_by_more_than_3px(tree):
    """clean keeps a proxy pixel only where it is within 3 px of the dense GT (the flow by its end-point error)."""
    gt = gt_labels(list_samples(tree, "multiview", usable_only=False)[3].gt)
    labels = dataclasses.replace(gt, d1=gt.d1.copy(), flow=gt.flow.copy())
    labels.d1[:8] += 3.5  # the top 8 rows 3.5 px off: outliers
    labels.d1[8:16] += 2.5  # the next 8 within 3 px: kept
    labels.flow[:, :10] += np.float32([3.0, 3.0])  # end-point error 4.24 px in the first 10 columns
    kept = within(labels, gt)
    assert not kept.valid["d1"][:8].any()
    np.testing.assert_array_equal(kept.valid["d1"][8:], gt.valid["d1"][8:])
    assert not kept.valid["flow"][:, :10].any()
    np.testing.assert_array_equal(kept.valid["flow"][:, 10:], gt.valid["flow"][:, 10:])
    np.testing.assert_array_equal(kept.valid["d2"], gt.valid["d2"])


def test_pair_items_keeps_every_gt_row_and_the_proxies_of_pair_10():
    items = [StoreItem("proxy", "kitti15/multiview/000001_09"), StoreItem("proxy", "kitti15/multiview/000001_10"),
             StoreItem("gt", "kitti15/training/000001_10"), StoreItem("proxy", "kitti15/multiview/000002_10")]
    t_of = {"kitti15/multiview/000001_09": 9, "kitti15/multiview/000001_10": 10, "kitti15/multiview/000002_10": 10}
    assert pair_items(items, t_of) == tuple(items[1:])
    assert pair_items(items, t_of, pair=9) == (items[0], items[2])
