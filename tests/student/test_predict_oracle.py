"""distill predict and predict_pair with an oracle student: which image reaches which input, which output which file.

The oracle returns, at every pixel, d1 = 255·L1, d2 = 255·R1 and flow = (255·L2, 255·R2) (red channel), so each
written value names the image it came from. The images are constant, with a value that encodes the sequence and
the image's role (10·(role+1) + seq): a reordered input, a D1/D2 swap or a pair written under another name
shows as a wrong number in one file.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from distill.labels.kitti_png import read_disp_png, read_flow_png, write_image
from distill.student import build_student
from distill.student.checkpoint import save_checkpoint

W, H = 24, 16
ROLES = ("l1", "r1", "l2", "r2")


def value(seq: int, role: str) -> int:
    return 10 * (ROLES.index(role) + 1) + seq


class Oracle(torch.nn.Module):
    """A stand-in DWARF: the outputs are the inputs' red channels in px (d1←L1, d2←R1, flow←(L2, R2))."""

    def __init__(self) -> None:
        super().__init__()
        self.p = torch.nn.Parameter(torch.zeros(1))  # predict_pair reads the device from the parameters

    def predict(self, l1, r1, l2, r2) -> dict[str, torch.Tensor]:
        return {"d1": 255 * l1[:, :1], "d2": 255 * r1[:, :1], "flow": 255 * torch.cat((l2[:, :1], r2[:, :1]), 1)}


def _tree(root: Path, seqs=(0, 3)) -> Path:
    d = root / "data_scene_flow" / "training"
    for s in seqs:
        for role in ROLES:
            cam = "image_2" if role[0] == "l" else "image_3"
            frame = 10 if role[1] == "1" else 11
            (d / cam).mkdir(parents=True, exist_ok=True)
            img = np.zeros((H, W, 3), np.uint8)
            img[..., 0] = value(s, role)
            img[..., 1:] = 200  # green and blue are not read by the oracle: a channel mix-up shows too
            write_image(d / cam / f"{s:06d}_{frame:02d}.png", img)
    return root


@pytest.fixture
def oracle(monkeypatch, tmp_path) -> Path:
    """A real checkpoint file (the CLI checks it) whose loading yields the oracle."""
    import distill.student.checkpoint

    path = save_checkpoint(tmp_path / "oracle.pt", build_student("tiny"), provenance={"schedule": "test"})
    monkeypatch.setattr(distill.student.checkpoint, "load_checkpoint",
                        lambda *a, **k: (Oracle(), {"variant": "tiny"}))
    return path


def test_predict_cli_feeds_l1_r1_l2_r2_and_writes_d1_d2_flow_where_they_belong(tmp_path, oracle, cli):
    root = _tree(tmp_path / "kitti")
    out = tmp_path / "pred"
    r = cli("predict", "--checkpoint", oracle, "--root", root, "--split", "training", "--out", out)
    assert r.code == 0, r.stderr
    for s in (0, 3):
        name = f"{s:06d}_10.png"
        d0, v0 = read_disp_png(out / "disp_0" / name)
        d1, v1 = read_disp_png(out / "disp_1" / name)
        fl, vf = read_flow_png(out / "flow" / name)
        assert v0.all() and v1.all() and vf.all()
        assert np.array_equal(d0, np.full((H, W), value(s, "l1"), np.float32)), (name, d0[0, 0])
        assert np.array_equal(d1, np.full((H, W), value(s, "r1"), np.float32)), (name, d1[0, 0])
        assert np.array_equal(fl[..., 0], np.full((H, W), value(s, "l2"), np.float32)), (name, fl[0, 0])
        assert np.array_equal(fl[..., 1], np.full((H, W), value(s, "r2"), np.float32)), (name, fl[0, 0])


def test_predict_pair_takes_l1_r1_l2_r2_in_order():
    from distill import predict_pair

    imgs = {}
    for role in ROLES:
        im = np.zeros((H, W, 3), np.uint8)
        im[..., 0] = value(5, role)
        imgs[role] = im
    out = predict_pair(Oracle(), imgs["l1"], imgs["r1"], imgs["l2"], imgs["r2"])
    assert out["d1"].shape == (H, W) and out["flow"].shape == (H, W, 2)
    np.testing.assert_allclose(out["d1"], value(5, "l1"), atol=1e-4)
    np.testing.assert_allclose(out["d2"], value(5, "r1"), atol=1e-4)
    np.testing.assert_allclose(out["flow"][..., 0], value(5, "l2"), atol=1e-4)
    np.testing.assert_allclose(out["flow"][..., 1], value(5, "r2"), atol=1e-4)


def test_write_prediction_puts_d1_in_disp_0_and_d2_in_disp_1(tmp_path):
    """Into a folder that does not exist yet (the three subfolders are created)."""
    from distill import write_prediction

    d1, d2 = np.full((H, W), 7.5, np.float32), np.full((H, W), 3.25, np.float32)
    flow = np.stack([np.full((H, W), -2.5, np.float32), np.full((H, W), 1.0, np.float32)], -1)
    write_prediction(tmp_path / "new", "000000_10.png", {"d1": d1, "d2": d2, "flow": flow})
    assert np.array_equal(read_disp_png(tmp_path / "new" / "disp_0" / "000000_10.png")[0], d1)
    assert np.array_equal(read_disp_png(tmp_path / "new" / "disp_1" / "000000_10.png")[0], d2)
    assert np.array_equal(read_flow_png(tmp_path / "new" / "flow" / "000000_10.png")[0], flow)


def test_predict_split_reports_progress_per_pair(tmp_path, oracle):
    from distill import predict_split

    calls = []
    s = predict_split(oracle, _tree(tmp_path / "kitti"), "training", tmp_path / "pred",
                      on_progress=lambda *a: calls.append(a))
    assert s.written == 2 and not s.failed
    assert calls == [(1, 2, "kitti15/training/000000_10"), (2, 2, "kitti15/training/000003_10")]
    assert predict_split(oracle, tmp_path / "kitti", "training", tmp_path / "again").written == 2  # no callback


def test_a_pair_whose_images_fail_still_counts_in_the_progress(tmp_path, oracle):
    from distill import predict_split

    root = _tree(tmp_path / "kitti")
    (root / "data_scene_flow" / "training" / "image_3" / "000000_10.png").write_bytes(b"not a png")
    calls = []
    s = predict_split(oracle, root, "training", tmp_path / "pred", on_progress=lambda *a: calls.append(a))
    assert s.written == 1 and len(s.failed) == 1 and "000000_10" in s.failed[0]
    assert calls == [(1, 2, "kitti15/training/000000_10"), (2, 2, "kitti15/training/000003_10")]


def test_write_prediction_keeps_a_disparity_of_one_step(tmp_path):
    """1/256 px is the PNG's smallest valid disparity; below it a pixel is written invalid (0)."""
    from distill import write_prediction

    d = np.array([[1 / 256, 0.99 / 256, 2.0]], np.float32)
    write_prediction(tmp_path, "000000_10.png", {"d1": d, "d2": d, "flow": np.zeros((1, 3, 2), np.float32)})
    got, valid = read_disp_png(tmp_path / "disp_0" / "000000_10.png")
    assert valid.tolist() == [[True, False, True]] and got[0, 0] == 1 / 256
