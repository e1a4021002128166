"""README "Python API": its code block runs as written on a tiny synthetic tree, and does what it says.

The block is read out of README.md and executed in a folder holding what it names (KITTI/, LABELS/ with the
tree's GT, RUN/stage1_gt.pt freshly saved), so the example cannot drift from the code.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.conftest import run_cli

README = Path(__file__).resolve().parents[1] / "README.md"
W, H = 128, 64


def api_block(text: str) -> str:
    """The first ```python block of the README's "## Python API" section."""
    section = text.split("\n## Python API\n", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    assert blocks, "README's Python API section has no ```python block"
    return blocks[0]


@pytest.fixture(scope="module")
def workdir(tmp_path_factory) -> Path:
    """KITTI/ (2 synthetic sequences, 128×64), LABELS/ (its GT) and RUN/stage1_gt.pt (a fresh tiny student)."""
    from distill import build_student, save_checkpoint
    from distill.synth import SynthConfig, generate_tree

    base = tmp_path_factory.mktemp("readme_api")
    generate_tree(base / "KITTI", SynthConfig(sequences=2, width=W, height=H, frames=12))
    r = run_cli("generate", "--root", base / "KITTI", "--split", "training", "--teacher", "gt",
                "--out", base / "LABELS", "--workers", "0")
    assert r.code == 0, r.stderr
    torch.manual_seed(0)
    save_checkpoint(base / "RUN" / "stage1_gt.pt", build_student("tiny"), provenance={"schedule": "test"})
    return base


@pytest.fixture
def ran(workdir, monkeypatch, one_thread) -> dict:
    """The namespace the README block leaves behind, run in ``workdir``."""
    monkeypatch.chdir(workdir)
    ns: dict = {"__name__": "readme_api"}
    exec(compile(api_block(README.read_text()), "README.md (Python API)", "exec"), ns)  # noqa: S102
    return ns


def test_readme_api_example(ran, workdir):
    from distill.labels import LabelStore, read_disp_png, read_image

    store = LabelStore(workdir / "LABELS")
    _dataset(ran, store, read_image)
    _augmented(ran)
    _prediction(ran, workdir, read_image, read_disp_png)
    _scores(ran)


def _dataset(ns, store, read_image):
    """Full size, float images equal to the PNGs / 255, labels equal to the store's on valid pixels."""
    ds, sample = ns["ds"], ns["sample"]
    assert len(ds) == store.table(status=None).num_rows == 2
    sid = sample["sample_id"]
    assert sid == store.ids()[0] == "kitti15/training/000000_10"
    row, labels = store.row(sid), store.read(sid)
    for k in ("l1", "r1", "l2", "r2"):
        assert sample[k].dtype == torch.float32 and sample[k].shape == (3, H, W)
        ref = read_image(Path(row["kitti_root"]) / row[k]).transpose(2, 0, 1) / np.float32(255)
        assert np.array_equal(sample[k].numpy(), ref)
    for c, ch in (("d1", 1), ("d2", 1), ("flow", 2)):
        value, valid = sample[c].numpy(), sample[f"valid_{c}"].numpy()[0]
        assert sample[c].dtype == torch.float32 and value.shape == (ch, H, W)
        assert sample[f"valid_{c}"].dtype == torch.bool and np.array_equal(valid, labels.valid[c])
        stored = labels.get(c)[None] if ch == 1 else labels.get(c).transpose(2, 0, 1)
        assert np.array_equal(value[:, valid], stored[:, valid]) and not value[:, ~valid].any()


def _augmented(ns):
    """The trainer's crop and dtypes; draws change with the epoch and repeat within one."""
    batch, train = ns["batch"], ns["train"]
    assert batch["l1"].shape == (2, 3, 320, 896) and batch["l1"].dtype == torch.float32
    assert batch["d1"].shape == (2, 1, 320, 896) and batch["valid_flow"].dtype == torch.bool
    assert float(batch["l1"].min()) >= 0.0 and float(batch["l1"].max()) <= 1.0
    train.set_epoch(0)
    a, again = train[0], train[0]
    train.set_epoch(1)
    b = train[0]
    assert torch.equal(a["l1"], again["l1"]) and torch.equal(a["d1"], again["d1"])
    assert not torch.equal(a["l1"], b["l1"])


def _prediction(ns, workdir, read_image, read_disp_png):
    """predict_pair is DWARF.predict on the four PNGs, in px; arrays give what paths give; predict_split agrees."""
    from distill import predict_pair

    model, pred = ns["model"], ns["pred"]
    assert ns["meta"]["variant"] == "tiny"
    assert {k: (v.shape, v.dtype) for k, v in pred.items()} == {
        "d1": ((H, W), np.float32), "d2": ((H, W), np.float32), "flow": ((H, W, 2), np.float32)}
    d = workdir / "KITTI/data_scene_flow/training"
    imgs = [read_image(d / f"image_{c}/000000_{t}.png") for c, t in ((2, 10), (3, 10), (2, 11), (3, 11))]
    with torch.no_grad():
        ref = model.predict(*(torch.from_numpy(im).permute(2, 0, 1)[None].float() / 255 for im in imgs))
    assert np.array_equal(pred["d1"], ref["d1"][0, 0].numpy())
    assert np.array_equal(pred["d2"], ref["d2"][0, 0].numpy())
    assert np.array_equal(pred["flow"], ref["flow"][0].permute(1, 2, 0).numpy())
    from_arrays = predict_pair(model, *imgs)
    assert all(np.array_equal(from_arrays[k], pred[k]) for k in pred)
    written, _ = read_disp_png(workdir / "PRED/disp_0/000000_10.png")
    # predict_split runs at --precision auto (bf16 on a CPU with native bf16), predict_pair by default in fp32
    auto = predict_pair(model, *imgs, precision="auto")
    assert np.abs(written - np.clip(auto["d1"], 0, None)).max() <= 1 / 256 + 1e-6  # the PNG's 1/256 px steps
    with pytest.raises(ValueError, match="uint8"):
        predict_pair(model, imgs[0].astype(np.float32), *imgs[1:])


def _scores(ns):
    """Every leaderboard rate in %, 100 × the devkit's 'all' fraction of the same metric."""
    scores = ns["scores"]
    names = {"D1": "disp_{}_0", "D2": "disp_{}_1", "Fl": "flow_{}", "SF": "scene_flow_{}"}
    assert set(scores) == {f"{n}-{s}" for n in names for s in ("all", "noc")}
    result = ns["evaluate_dirs"]("KITTI/data_scene_flow/training", "PRED")
    for n, metric in names.items():
        for short, gt in (("all", "occ"), ("noc", "noc")):
            assert scores[f"{n}-{short}"] == pytest.approx(100 * result.rates(metric.format(gt))["all"])
            assert 0.0 < scores[f"{n}-{short}"] <= 100.0  # an untrained student misses most pixels


def test_public_names_resolve():
    """Every name in the packages' __all__ imports (they are loaded on first use)."""
    import distill
    import distill.labels

    for pkg in (distill, distill.labels):
        for name in pkg.__all__:
            assert getattr(pkg, name) is not None, f"{pkg.__name__}.{name}"
    with pytest.raises(AttributeError):
        distill.no_such_name  # noqa: B018
