"""[train] proxy_weight = "confidence": the loss weighs each proxy pixel by its confidence, the data path reads the
confidences only when asked, and the key enters a run's config only when set."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from distill.labels.errors import ConfigError
from distill.labels.store import LabelStore
from distill.training.config_file import read_config
from distill.training.data import StoreItem, StoreSource, TrainDataset
from distill.training.losses import LossConfig, kitti_loss, masked_l1, masks4, weights4
from distill.training.stages import ScheduleConfig, Selection, build_schedule
from tests.conftest import run_cli

CFG = LossConfig()


def _batch(seed: int = 0, b: int = 2, h: int = 16, w: int = 24):
    g = torch.Generator().manual_seed(seed)
    valid = [torch.rand(b, 1, h, w, generator=g) > 0.3 for _ in range(3)]
    target = torch.randn(b, 4, h, w, generator=g)
    pred = torch.randn(b, 4, h, w, generator=g)
    return pred, target, masks4(*valid)


def test_all_ones_confidence_gives_the_mask_loss_exactly():
    pred, target, mask = _batch()
    ones = torch.ones_like(mask[:, :1])
    weighted = weights4(mask, ones, ones, ones)
    assert torch.equal(weighted, mask)
    small = torch.nn.functional.avg_pool2d(pred, 2)  # a coarser level, upsampled inside the loss
    assert torch.equal(kitti_loss([pred, small], target, weighted, CFG)["level2"],
                       kitti_loss([pred, small], target, mask, CFG)["level2"])


def test_a_pixel_of_confidence_zero_has_zero_gradient_and_others_scale():
    pred, target, mask = _batch(1)
    mask = torch.ones_like(mask)
    conf = torch.ones_like(mask[:, :1])
    conf[0, 0, 3, 5] = 0.0
    conf[1, 0, 7, 2] = 0.25
    p = pred.clone().requires_grad_(True)
    w = torch.tensor([CFG.eps_d1, CFG.eps_d2, CFG.eps_flow, CFG.eps_flow])
    masked_l1(p, target, weights4(mask, conf, conf, conf), w).backward()
    assert torch.equal(p.grad[0, :, 3, 5], torch.zeros(4))
    ratio = p.grad[1, :, 7, 2] / (w * torch.sign(pred - target)[1, :, 7, 2] / 2)
    assert torch.allclose(ratio, torch.full((4,), 0.25))


def test_schedule_key_selects_the_proxy_weight_and_gt_stays_masked():
    assert {s.selection.weight for s in build_schedule("px-then-gt", "smoke")} == {"mask"}
    px, gt = build_schedule("px-then-gt", "smoke", ScheduleConfig(proxy_weight="confidence"))
    assert (px.selection.weight, gt.selection.weight) == ("confidence", "mask")
    with pytest.raises(ConfigError, match="proxy_weight"):
        Selection("proxy", "multiview", weight="soft")
    with pytest.raises(ConfigError, match=r"\[train\] proxy_weight must be one of mask, confidence"):
        read_config(None, ("train.proxy_weight=soft",))
    assert read_config(None, ("train.proxy_weight=confidence",))["train"].proxy_weight == "confidence"


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    from distill.synth import SynthConfig, generate_tree

    base = tmp_path_factory.mktemp("pxw")
    root = generate_tree(base / "kitti", SynthConfig(sequences=3, width=256, height=128, seed=3, frames=12))
    px = base / "px"
    r = run_cli("generate", "--root", root, "--split", "multiview", "--teacher", "opencv", "--out", px,
                "--sequences", "0-1", "--workers", "0")
    assert r.code == 0, r.stderr
    return {"root": root, "px": px, "base": base}


def test_data_path_reads_confidences_only_when_asked(tree):
    store = LabelStore(tree["px"])
    sid = store.ids()[0]
    items = [StoreItem("proxy", sid), StoreItem("gt", sid)]  # the same rows in the GT role: weight 1 where valid
    plain = StoreSource({"proxy": store, "gt": store}, items, tree["root"])
    asked = StoreSource({"proxy": store, "gt": store}, items, tree["root"], confidence=True)
    assert not plain.load(0)[1].confidence and set(asked.load(0)[1].confidence) == {"d1", "d2", "flow"}
    assert not asked.load(1)[1].confidence
    stage = build_schedule("px", "smoke", ScheduleConfig(proxy_weight="confidence"))[0]
    assert not any(k.startswith("conf_") for k in TrainDataset(plain, stage.augment)[(0, 0, 0)])
    ds = TrainDataset(asked, stage.augment)
    batch = ds.__getitems__([(0, 0, 0), (1, 0, 0)])
    for c in ("d1", "d2", "flow"):
        conf, valid = batch[f"conf_{c}"], batch[f"valid_{c}"]
        assert conf.dtype == torch.float32 and conf.min() >= 0 and conf.max() <= 1
        assert torch.equal(conf[1], valid[1].float())  # a GT row: 1 where valid
        assert not conf[0][~valid[0]].any() and conf[0][valid[0]].mean() < 1  # a proxy row: its confidence
        assert torch.equal(batch[c], torch.stack([ds[(0, 0, 0)][c], ds[(1, 0, 0)][c]]))


def _train_args(tree, out, *extra):
    return ["train", "--schedule", "px", "--root", tree["root"], "--labels", tree["px"], "--out", out,
            "--preset", "smoke", "--variant", "tiny", "--workers", "0", "--seed", "1", *extra]


def test_config_round_trips_and_a_tiny_run_trains_with_it(tree, one_thread, monkeypatch):
    import distill.training.loop as loop

    calls = []
    monkeypatch.setattr(loop, "weights4", lambda mask, *conf: calls.append(1) or weights4(mask, *conf))
    out = tree["base"] / "run"
    plain = run_cli(*_train_args(tree, out, "--print-config"))
    assert plain.code == 0, plain.stderr
    assert "proxy_weight =" not in plain.stdout  # unset: not in the config, so existing keys stay as they are
    r = run_cli(*_train_args(tree, out, "--print-config", "--set", "train.proxy_weight=confidence"))
    assert r.code == 0 and 'proxy_weight = "confidence"' in r.stdout, r.stderr
    printed = tree["base"] / "printed.toml"
    printed.write_text(r.stdout)
    again = run_cli("train", "--config", printed, "--out", out, "--workers", "0", "--print-config")
    assert again.code == 0 and again.stdout == r.stdout, again.stderr
    done = run_cli("train", "--config", printed, "--out", out, "--workers", "0", "--set", "train.steps=2")
    assert done.code == 0, done.stderr[-3000:]
    assert len(calls) == 2  # both steps weighed their proxies
    assert 'proxy_weight = "confidence"' in (out / "config.toml").read_text()


def test_a_label_set_without_confidence_is_refused_before_any_step():
    from types import SimpleNamespace

    from distill.labels.schema import Labels
    from distill.training.plan import _check_weight

    class Store:
        def read(self, sample_id, extras=True):
            return Labels(d1=np.zeros((2, 2), np.float32), valid={"d1": np.ones((2, 2), bool)})

    stages = build_schedule("px", "smoke", ScheduleConfig(proxy_weight="confidence"))
    items = ((StoreItem("proxy", "a"),),)
    with pytest.raises(ConfigError, match="carry no confidence"):
        _check_weight(stages, {"proxy": Store()}, items, SimpleNamespace(labels="L"))
    _check_weight(build_schedule("px", "smoke"), {"proxy": Store()}, items, SimpleNamespace(labels="L"))
