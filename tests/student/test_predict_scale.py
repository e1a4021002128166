"""scale="auto" / "native" with an oracle student whose outputs are known functions of the size it sees.

The oracle, run at W×H px, returns d1 = 4 px, d2 = W/16 + 1 px, flow = (3, 1.5) px everywhere: constants survive a
bilinear resize exactly, so auto's rescaling is checked to float tolerance (d1 and u × the width ratio, v × the
height ratio), and d2 says which width the network ran at.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import torch

from distill.labels.kitti_png import read_disp_png, read_flow_png, write_image
from distill.student.scale import TrainedScale, far_from_scale, run_size

TRAINED = TrainedScale(32, 16, (32, 16), "test")
W, H = 64, 25  # 2× the trained width; the aspect kept: the network runs at 32×12 (round(12.5) = 12)
NET = (32, 12)


class Oracle(torch.nn.Module):
    """A stand-in DWARF (DWARF.predict's interface) with the outputs of the module docstring; ``seen`` holds the
    (W, H) of every call's four inputs."""

    def __init__(self, trained: TrainedScale | None = TRAINED) -> None:
        super().__init__()
        self.p = torch.nn.Parameter(torch.zeros(1))
        if trained is not None:
            self.trained_scale = trained
        self.seen: list[tuple[tuple[int, int], ...]] = []

    def predict(self, l1, r1, l2, r2) -> dict[str, torch.Tensor]:
        self.seen.append(tuple((x.shape[-1], x.shape[-2]) for x in (l1, r1, l2, r2)))
        n, _, h, w = l1.shape
        ones = torch.ones(n, 1, h, w)
        return {"d1": 4 * ones, "d2": (w / 16 + 1) * ones, "flow": torch.cat((3 * ones, 1.5 * ones), 1)}


def _images(w: int = W, h: int = H) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    return [rng.integers(0, 256, (h, w, 3), dtype=np.uint8) for _ in range(4)]


def test_auto_runs_at_the_trained_width_and_rescales_the_outputs_back():
    from distill import predict_pair

    model = Oracle()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # auto runs at the trained scale: no warning
        out = predict_pair(model, *_images(), scale="auto")
    assert model.seen == [(NET,) * 4]
    rx, ry = W / NET[0], H / NET[1]
    assert out["d1"].shape == out["d2"].shape == (H, W) and out["flow"].shape == (H, W, 2)
    np.testing.assert_allclose(out["d1"], 4 * rx, rtol=1e-6)  # 2×
    np.testing.assert_allclose(out["d2"], (NET[0] / 16 + 1) * rx, rtol=1e-6)
    np.testing.assert_allclose(out["flow"][..., 0], 3 * rx, rtol=1e-6)
    np.testing.assert_allclose(out["flow"][..., 1], 1.5 * ry, rtol=1e-6)  # 25 / 12, not 2
    assert all(a.dtype == np.float32 for a in out.values())


def test_native_leaves_the_values_untouched():
    from distill import predict_pair

    model = Oracle()
    out = predict_pair(model, *_images(), scale="native")
    assert model.seen == [((W, H),) * 4]
    np.testing.assert_array_equal(out["d1"], 4)
    np.testing.assert_array_equal(out["d2"], W / 16 + 1)
    np.testing.assert_array_equal(out["flow"][..., 0], 3)
    np.testing.assert_array_equal(out["flow"][..., 1], 1.5)


def test_auto_at_the_trained_size_passes_the_images_through():
    from distill.student.inference import predict_images

    model = Oracle(TrainedScale(W, H))
    imgs = _images()
    out, size = predict_images(model, imgs, scale="auto")
    assert size == (W, H) and model.seen == [((W, H),) * 4]
    np.testing.assert_array_equal(out["d2"], W / 16 + 1)


def test_run_size_keeps_the_aspect_and_kitti_runs_320_wide():
    assert run_size(TrainedScale(320, 128), (1242, 375), "auto") == (320, 97)
    assert run_size(TrainedScale(320, 128), (1242, 375), "native") == (1242, 375)
    assert run_size(None, (1242, 375), "auto") == (1242, 375)
    assert run_size(TrainedScale(320, 128), (160, 64), "auto") == (320, 128)  # enlarged too
    # KITTI's frames vary from 1224 to 1242 px: a student trained on them runs each at its own size
    assert run_size(TrainedScale(1242, 375), (1224, 370), "auto") == (1224, 370)
    assert run_size(TrainedScale(1242, 375), (1000, 300), "auto") == (1242, 373)


def test_native_far_from_the_trained_scale_warns_in_one_line():
    from distill import predict_pair

    with pytest.warns(UserWarning) as caught:
        predict_pair(Oracle(), *_images(4 * 32, 4 * 16), scale="native")
    assert len(caught) == 1
    line = str(caught[0].message)
    assert "\n" not in line and line.startswith("warning: the student was trained at 32×16 px and runs at 128×64")
    assert far_from_scale(TRAINED, (64, 32)) is None  # 2×: within its range
    assert far_from_scale(TRAINED, (15, 16)) is not None  # under ½ its width
    assert far_from_scale(None, (10_000, 10_000)) is None


def test_a_model_without_a_recorded_scale_runs_native_with_no_warning():
    from distill import predict_pair

    model = Oracle(trained=None)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = predict_pair(model, *_images(8 * 32, 8 * 16), scale="auto")
    assert model.seen == [((256, 128),) * 4]
    np.testing.assert_array_equal(out["d1"], 4)


def test_a_bad_scale_is_a_config_error():
    from distill import predict_pair
    from distill.labels.errors import ConfigError

    with pytest.raises(ConfigError, match="--scale must be one of auto, native"):
        predict_pair(Oracle(), *_images(), scale="half")


# --- the checkpoint records and the CLI ------------------------------------------------------------------------


def test_checkpoints_carry_their_scale(tmp_path):
    from distill.student import build_student
    from distill.student.checkpoint import load_checkpoint, save_checkpoint
    from distill.student.pretrained import load_pretrained, names

    m = build_student("tiny")
    with_scale = save_checkpoint(tmp_path / "a.pt", m, provenance={"scale": TRAINED.to_dict()})
    model, meta = load_checkpoint(with_scale)
    assert meta["scale"] == model.trained_scale == TRAINED
    model, meta = load_checkpoint(save_checkpoint(tmp_path / "b.pt", m, provenance={}))
    assert meta["scale"] is None and model.trained_scale is None
    for name in names():  # the shipped students: their records' synthetic frames (the .pt files are unchanged)
        model, record = load_pretrained(name)
        assert (model.trained_scale.width, model.trained_scale.height) == (320, 128), name
        assert model.trained_scale.crop == tuple(record["pretrain"]["crop"]), name


def _tree(root: Path) -> Path:
    d = root / "data_scene_flow" / "training"
    for cam in ("image_2", "image_3"):
        (d / cam).mkdir(parents=True, exist_ok=True)
        for frame in (10, 11):
            write_image(d / cam / f"000000_{frame:02d}.png", _images(4 * 32, 4 * 16)[0])
    return root


@pytest.fixture
def oracle_ckpt(monkeypatch, tmp_path):
    """A real checkpoint file (the CLI checks it) whose loading yields the oracle; ``trained`` sets its scale."""
    import distill.student.checkpoint
    from distill.student import build_student
    from distill.student.checkpoint import save_checkpoint

    path = save_checkpoint(tmp_path / "oracle.pt", build_student("tiny"), provenance={})

    def use(trained):
        monkeypatch.setattr(distill.student.checkpoint, "load_checkpoint",
                            lambda *a, **k: (Oracle(trained), {"variant": "tiny", "scale": trained}))
        return path

    return use


def _warnings(stderr: str) -> list[str]:
    return [ln for ln in stderr.splitlines() if ln.startswith("warning:")]


def test_predict_cli_scale_flag_and_its_warning(tmp_path, oracle_ckpt, cli):
    root = _tree(tmp_path / "kitti")
    ckpt = oracle_ckpt(TRAINED)
    base = ("predict", "--checkpoint", ckpt, "--root", root, "--split", "training", "--device", "cpu")
    auto = cli(*base, "--out", tmp_path / "auto")
    assert auto.code == 0, auto.stderr
    assert _warnings(auto.stderr) == [] and "scale auto: trained at 32×16, ran at 32×16" in auto.stdout
    d1, _ = read_disp_png(tmp_path / "auto" / "disp_0" / "000000_10.png")
    flow, _ = read_flow_png(tmp_path / "auto" / "flow" / "000000_10.png")
    assert d1.shape == (64, 128)
    np.testing.assert_allclose(d1, 16, atol=1 / 256)  # 4 px × 4
    np.testing.assert_allclose(flow[..., 0], 12, atol=1 / 64)
    np.testing.assert_allclose(flow[..., 1], 6, atol=1 / 64)

    native = cli(*base, "--out", tmp_path / "native", "--scale", "native", "--json")
    assert native.code == 0, native.stderr
    lines = _warnings(native.stderr)
    assert len(lines) == 1 and "trained at 32×16 px and runs at 128×64 px" in lines[0]
    import json

    summary = json.loads(native.stdout)
    assert summary["warning"] == lines[0] and summary["scale"] == "native" and summary["ran_at"] == [128, 64]
    np.testing.assert_allclose(read_disp_png(tmp_path / "native" / "disp_0" / "000000_10.png")[0], 4)

    bad = cli(*base, "--out", tmp_path / "bad", "--scale", "half")
    assert bad.code == 2 and "Traceback" not in bad.stderr


def test_predict_cli_without_a_recorded_scale_runs_native_silently(tmp_path, oracle_ckpt, cli):
    root = _tree(tmp_path / "kitti")
    r = cli("predict", "--checkpoint", oracle_ckpt(None), "--root", root, "--split", "training",
            "--out", tmp_path / "p", "--device", "cpu")
    assert r.code == 0, r.stderr
    assert _warnings(r.stderr) == [] and "trained at an unrecorded size, ran at 128×64" in r.stdout
    np.testing.assert_allclose(read_disp_png(tmp_path / "p" / "disp_0" / "000000_10.png")[0], 4)
