"""FT3DSource (distill/training/ft3d.py) on real FlyingThings3D PFM/PNG samples in the subset layout.

The CamLiFlow demo files are from the DispNet/FlowNet2 *subset* (negative left disparities); the RAFT-3D ones from the
full release (positive). The disparity change and the flow are written here from known values (no real
disparity_change or flow file is public), so D2 = disparity + change and the flow can be checked exactly.
"""

from __future__ import annotations

import shutil
from dataclasses import replace

import numpy as np
import pytest

from distill.labels.errors import DataError
from distill.labels.flo import write_flo
from distill.labels.pfm import read_pfm, write_pfm


def _tree(root, split, image1, image2, disp, change, flow):
    """One pair 0 → 1 in ROOT/split/...; frame 1 gets images only (the last frame of a sequence has no pair)."""
    base = root / split
    for side in ("left", "right"):
        (base / "image_clean" / side).mkdir(parents=True)
        shutil.copy(image1, base / "image_clean" / side / "0000000.png")  # no real right view: the left one stands in
        shutil.copy(image2, base / "image_clean" / side / "0000001.png")
    (base / "disparity" / "left").mkdir(parents=True)
    shutil.copy(disp, base / "disparity" / "left" / "0000000.pfm")
    for sub in ("disparity_change", "flow"):
        (base / sub / "left" / "into_future").mkdir(parents=True)
    write_pfm(base / "disparity_change" / "left" / "into_future" / "0000000.pfm", change)
    write_flo(base / "flow" / "left" / "into_future" / "0000000.flo", flow)
    return root


def _known(h, w):
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    flow = np.dstack([xx / w * 8 - 4, yy / h * 3 - 1]).astype(np.float32)  # u in [-4, 4), v in [-1, 2)
    return flow


@pytest.mark.parametrize("kind", ["subset_negative", "full_positive"])
def test_ft3d_source_signs_and_d2(sceneflow_samples, tmp_path, kind):
    from distill.training.ft3d import FT3DSource

    if kind == "subset_negative":
        d = sceneflow_samples / "camliflow_ft3d_subset"
        im1, im2, disp_file = d / "demo_image1.png", d / "demo_image2.png", d / "demo_disp1.pfm"
    else:
        d = sceneflow_samples / "raft3d_flyingthings3d"
        im1, im2, disp_file = d / "image1.png", d / "image2.png", d / "disp1.pfm"
    disp = read_pfm(disp_file)
    h, w = disp.shape
    sign = -1.0 if kind == "subset_negative" else 1.0
    assert (sign * disp > 0).mean() > 0.99  # the real files hold the sign the spec says
    # the object comes 0.5 px closer on the left half (|d| grows), 1 px farther on the right (stored in the file's sign)
    change = np.where(np.arange(w)[None, :] < w // 2, 0.5, -1.0).astype(np.float32).repeat(h, 0) * np.float32(sign)
    flow = _known(h, w)
    root = _tree(tmp_path / "ft3d", "train", im1, im2, disp_file, change, flow)
    src = FT3DSource(root, "train")
    assert len(src) == 1 and src.name(0) == "ft3d/train/0000000"
    imgs, lab = src.load(0)
    assert imgs["l1"].shape == (h, w, 3) and imgs["l1"].dtype == np.uint8
    np.testing.assert_allclose(lab.d1, np.abs(disp), rtol=0, atol=1e-5)  # positive px, our convention
    assert lab.d1.min() > 0
    expect_d2 = np.abs(disp) + np.where(np.arange(w)[None, :] < w // 2, 0.5, -1.0)
    np.testing.assert_allclose(lab.d2, expect_d2, rtol=0, atol=1e-4)  # D2 = disparity + change, absolute
    np.testing.assert_array_equal(lab.flow, flow)  # flow is never negated
    assert lab.valid["d1"].all() and lab.valid["flow"].all()


def test_ft3d_train_stage_builds_model_unit_targets(sceneflow_samples, tmp_path):
    """Through the Dataset and the loss targets: the subset's negative disparity/20 is what the network regresses."""
    import torch

    from distill.training.data import TrainDataset
    from distill.training.ft3d import FT3DSource
    from distill.training.losses import targets
    from distill.training.stages import ft3d_stage

    d = sceneflow_samples / "camliflow_ft3d_subset"
    disp = read_pfm(d / "demo_disp1.pfm")
    h, w = disp.shape
    change = np.full((h, w), -2.0, np.float32)  # subset sign: 2 px closer
    root = _tree(tmp_path / "ft3d", "train", d / "demo_image1.png", d / "demo_image2.png", d / "demo_disp1.pfm",
                 change, _known(h, w))
    aug = replace(ft3d_stage("smoke").augment, pad_to=(w, h), crop=(w, h), color_p=0.0, zoom_p=0.0)  # no randomness
    item = TrainDataset(FT3DSource(root), aug, seed=0)[0]
    t = targets(item["d1"][None], item["d2"][None], item["flow"][None])[0]
    np.testing.assert_allclose(t[0].numpy(), disp / 20, atol=1e-6)  # −|D1|/20 = the subset's value/20
    np.testing.assert_allclose(t[1].numpy(), (disp + change) / 20, atol=1e-6)
    assert torch.allclose(t[2:].permute(1, 2, 0), torch.from_numpy(_known(h, w)) / 20)


def test_ft3d_source_refuses_a_tree_without_pairs(tmp_path):
    from distill.training.ft3d import FT3DSource

    with pytest.raises(DataError, match="image_clean/left"):
        FT3DSource(tmp_path, "train")
    (tmp_path / "train" / "image_clean" / "left").mkdir(parents=True)
    with pytest.raises(DataError, match="no complete pair"):
        FT3DSource(tmp_path, "train")


def test_an_ft3d_stage_records_flyingthings3d_frames_as_its_scale(sceneflow_samples, tmp_path):
    """The export's provenance scale (distill.training.trained_scale): the frames' size, the crop beside it."""
    from types import SimpleNamespace

    from distill.training.stages import ft3d_stage
    from distill.training.trained_scale import stage_scale

    d = sceneflow_samples / "camliflow_ft3d_subset"
    disp = read_pfm(d / "demo_disp1.pfm")
    h, w = disp.shape
    root = _tree(tmp_path / "ft3d", "train", d / "demo_image1.png", d / "demo_image2.png", d / "demo_disp1.pfm",
                 np.zeros((h, w), np.float32), _known(h, w))
    stage = ft3d_stage("smoke")
    plan = SimpleNamespace(request=SimpleNamespace(schedule="ft3d", ft3d=root), stages=(stage,), items=((),))
    assert stage_scale(plan, 0) == {"width": w, "height": h, "crop": list(stage.augment.crop), "source": "frames"}
    plan.request.ft3d = tmp_path / "absent"
    crop = list(stage.augment.crop)
    assert stage_scale(plan, 0) == {"width": crop[0], "height": crop[1], "crop": crop, "source": "crop"}
