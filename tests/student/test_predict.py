"""distill predict: a tiny KITTI tree -> submission PNGs that the codecs read back at the right size."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from distill.labels.kitti_png import read_disp_png, read_flow_png, write_disp_png, write_flow_png, write_image
from distill.student import build_student
from distill.student.checkpoint import save_checkpoint

W, H = 60, 40


def _tree(root: Path, split_dir: str, frames, seqs=(0, 1), gt: bool = False) -> Path:
    rng = np.random.default_rng(0)
    d = root / split_dir
    for s in seqs:
        for f in frames:
            for cam in ("image_2", "image_3"):
                (d / cam).mkdir(parents=True, exist_ok=True)
                write_image(d / cam / f"{s:06d}_{f:02d}.png", rng.integers(0, 256, (H, W, 3), dtype=np.uint8))
        if gt:
            for g in ("disp_occ_0", "disp_noc_0", "disp_occ_1", "disp_noc_1"):
                (d / g).mkdir(parents=True, exist_ok=True)
                write_disp_png(d / g / f"{s:06d}_10.png", np.full((H, W), 5.0, np.float32))
            for g in ("flow_occ", "flow_noc"):
                (d / g).mkdir(parents=True, exist_ok=True)
                write_flow_png(d / g / f"{s:06d}_10.png", np.full((H, W, 2), 1.0, np.float32))
    return root


@pytest.fixture(scope="module")
def ckpt(tmp_path_factory) -> Path:
    torch.manual_seed(0)
    p = tmp_path_factory.mktemp("ck") / "tiny.pt"
    return save_checkpoint(p, build_student("tiny"), provenance={"schedule": "test"})


def test_predict_training_writes_readable_pngs(tmp_path, ckpt, cli):
    root = _tree(tmp_path / "kitti", "data_scene_flow/training", (10, 11), gt=True)
    out = tmp_path / "pred"
    r = cli("predict", "--checkpoint", ckpt, "--root", root, "--split", "training", "--out", out, "--json",
            "--precision", "fp32")  # fp32: the values are compared with the fp32 forward below
    assert r.code == 0, r.stderr
    assert '"written": 2' in r.stdout
    for s in (0, 1):
        d0, v0 = read_disp_png(out / "disp_0" / f"{s:06d}_10.png")
        d1, _ = read_disp_png(out / "disp_1" / f"{s:06d}_10.png")
        fl, vf = read_flow_png(out / "flow" / f"{s:06d}_10.png")
        assert d0.shape == (H, W) and d1.shape == (H, W) and fl.shape == (H, W, 2)
        assert vf.all() and (d0[v0] > 0).all() and np.isfinite(fl).all()
    # the values written are those of the model (within the PNG quantisation)
    from distill.kitti import list_samples
    from distill.student.checkpoint import load_checkpoint
    from distill.student.predict import _load_images

    model, _ = load_checkpoint(ckpt)
    s = list_samples(root, "training")[0]
    x = [torch.from_numpy(im).permute(2, 0, 1)[None].float() / 255 for im in _load_images(s)]
    with torch.no_grad():
        ref = model.predict(*x)
    fl, _ = read_flow_png(out / "flow" / "000000_10.png")
    assert np.abs(fl - ref["flow"][0].permute(1, 2, 0).numpy()).max() <= 1 / 64 + 1e-4
    for folder, key in (("disp_0", "d1"), ("disp_1", "d2")):  # D1 in disp_0, D2 in disp_1; < 1/256 px is invalid
        d, valid = read_disp_png(out / folder / "000000_10.png")
        want = ref[key][0, 0].numpy()
        assert np.array_equal(valid, want * 256 >= 1) and np.abs(d - want)[valid].max() <= 1 / 256 + 1e-5, folder


def test_predict_multiview_names_and_sequences(tmp_path, ckpt, cli):
    root = _tree(tmp_path / "kitti", "data_scene_flow_multiview/testing", range(21), seqs=(0, 3))
    out = tmp_path / "pred"
    r = cli("predict", "--checkpoint", ckpt, "--root", root, "--split", "multiview-testing", "--sequences", "3",
            "--out", out, "--precision", "bf16")
    assert r.code == 0, r.stderr
    names = sorted(p.name for p in (out / "flow").iterdir())
    assert names == [f"000003_{t:02d}.png" for t in range(20)]
    assert sorted(p.name for p in (out / "disp_1").iterdir()) == names


def test_predict_errors(tmp_path, ckpt, cli):
    root = _tree(tmp_path / "kitti", "data_scene_flow/testing", (10, 11), seqs=(0,))
    r = cli("predict", "--checkpoint", tmp_path / "missing.pt", "--root", root, "--split", "testing", "--out", tmp_path)
    assert r.code == 1 and "missing.pt" in r.stderr
    r = cli("predict", "--checkpoint", ckpt, "--root", root, "--split", "testing", "--out", tmp_path / "o",
            "--variant", "full")
    assert r.code == 2 and "tiny" in r.stderr and "full" in r.stderr
    r = cli("predict", "--checkpoint", ckpt, "--root", tmp_path / "nowhere", "--split", "testing", "--out", tmp_path)
    assert r.code == 1 and "nowhere" in r.stderr
    r = cli("predict", "--checkpoint", ckpt, "--root", root, "--split", "testing", "--out", tmp_path / "o",
            "--precision", "fp8")
    assert r.code == 2 and "precision" in r.stderr


def test_predict_reports_unusable_pairs_and_exits_3(tmp_path, ckpt, cli):
    """A truncated, a missing and a zero-byte image: the other pairs are written, each bad one is named, exit 3."""
    root = _tree(tmp_path / "kitti", "data_scene_flow/training", (10, 11), seqs=(0, 1, 2, 3))
    d = root / "data_scene_flow/training"
    png = d / "image_2/000001_10.png"
    png.write_bytes(png.read_bytes()[:-40])
    (d / "image_3/000002_11.png").unlink()
    (d / "image_2/000003_11.png").write_bytes(b"")
    out = tmp_path / "pred"
    r = cli("predict", "--checkpoint", ckpt, "--root", root, "--split", "training", "--out", out)
    assert r.code == 3, r.stderr
    assert "wrote 1 predictions" in r.stdout and "3 pairs failed" in r.stdout
    failed = [ln for ln in r.stderr.splitlines() if ln.startswith("failed: ")]
    assert len(failed) == 3 and "Traceback" not in r.stderr
    for sid, name in ((1, "000001_10.png"), (2, "000002_11.png"), (3, "000003_11.png")):
        assert any(f"kitti15/training/{sid:06d}_10" in ln and name in ln for ln in failed), (name, failed)
    assert sorted(p.name for p in (out / "flow").iterdir()) == ["000000_10.png"]
    r = cli("predict", "--checkpoint", ckpt, "--root", root, "--split", "training", "--sequences", "1-3",
            "--out", tmp_path / "none", "--json")  # nothing usable at all: still a finished run with failures
    assert r.code == 3 and '"written": 0' in r.stdout


def test_student_info_cli(cli):
    import json

    r = cli("student", "info", "--variant", "baseline", "--size", "128x64", "--json")  # W×H, as configs' [W, H]
    assert r.code == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["params"] == 5_055_296 and d["flops_total"] > d["flops_counted"] > 0 and d["size"] == [128, 64]
    for bad in ("60x128", "128x60", "128", "wide"):
        r = cli("student", "info", "--size", bad)
        assert r.code == 2 and "WxH" in r.stderr, (bad, r.stderr)


@pytest.mark.slow
def test_predict_real_kitti_then_eval(kitti_a, ckpt, tmp_path, cli):
    """Real KITTI files (1242×375, reflect-padded to 1280×384): the submission is read back by ``distill eval``.

    Short form: one sequence; DISTILL_FULL=1: both.
    """
    import json

    from tests.conftest import FULL

    out = tmp_path / "pred"
    seqs = [] if FULL else ["--sequences", "2"]
    r = cli("predict", "--checkpoint", ckpt, "--root", kitti_a, "--split", "training", "--out", out, *seqs)
    assert r.code == 0, r.stderr
    files = sorted((out / "flow").iterdir())
    assert len(files) == (2 if FULL else 1)
    from distill.labels.kitti_png import png_size

    for f in files:
        assert png_size(f) == png_size(kitti_a / "training" / "image_2" / f.name)
    r = cli("eval", "--gt", kitti_a / "training", "--pred", out, "--json")
    by_root = cli("eval", "--root", kitti_a, "--pred", out, "--json")  # --root finds the same GT folder
    assert by_root.code == 0 and by_root.stdout == r.stdout, by_root.stderr
    assert r.code == 0, r.stderr
    assert json.loads(r.stdout)  # an untrained net: the numbers are not checked, only that eval accepts the files


def test_bf16_prediction_of_the_shipped_student_stays_within_1_percent_of_fp32(kitti_a):
    """What --precision auto runs on a CPU with native bf16: the trained student on a real KITTI pair, at its
    trained scale and at the full frame (the encoder in fp32; all in bf16 the full frame moved by 5 %)."""
    from distill.labels.kitti_png import read_image
    from distill.student.inference import predict_pair
    from distill.student.pretrained import load_student

    model = load_student()
    folder = kitti_a / "training"
    images = [read_image(folder / cam / f"000002_{t}.png") for t in ("10", "11") for cam in ("image_2", "image_3")]
    for scale in ("auto", "native"):
        ref = predict_pair(model, *images, precision="fp32", scale=scale)
        out = predict_pair(model, *images, precision="bf16", scale=scale)
        for key in ("d1", "d2", "flow"):
            rel = np.linalg.norm(out[key] - ref[key]) / np.linalg.norm(ref[key])
            assert 0 < rel < 0.01, (scale, key, rel)
