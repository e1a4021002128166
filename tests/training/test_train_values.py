"""`distill train` on a tiny GT run, checked against values computed here, through the public command only.

- The learning rate in the optimiser at each update is the schedule's: read at the optimiser (a global step
  pre-hook of torch.optim, whatever optimiser the loop builds) and compared with the documented rule
  (docs/training.md): lr0 halved at 25k, 35k and 45k of 50k steps, scaled to the run's length, an update at
  0-based step s using the value after boundary b iff s > b.
- The validation scores the run reports are the benchmark's outlier rates of the exported weights' predictions on
  the held-out pair, computed from the definition (tests/training/_rates.py), not by distill.metrics.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import torch

from tests.conftest import run_cli

STEPS, LR0 = 8, 1e-3
W, H = 128, 64


def expected_lr(step: int) -> float:
    boundaries = [round(b * STEPS / 50_000) for b in (25_000, 35_000, 45_000)]  # 4, 6, 7 for 8 steps
    return LR0 / 2 ** sum(step > b for b in boundaries)


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A finished 8-step gt run on 2 synthetic sequences (validation on sequence 1), with the optimiser's lr at
    every update."""
    from torch.optim.optimizer import register_optimizer_step_pre_hook

    from distill.synth import SynthConfig, generate_tree

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    base = tmp_path_factory.mktemp("train_values")
    root = generate_tree(base / "kitti", SynthConfig(sequences=2, width=W, height=H, seed=5, frames=12))
    gt = base / "gt"
    r = run_cli("generate", "--root", root, "--split", "training", "--teacher", "gt", "--out", gt, "--workers", "0")
    assert r.code == 0, r.stderr
    cfg = base / "cfg.toml"
    cfg.write_text(f"[train]\nsteps = {STEPS}\nlr0 = {LR0}\nbatch = 1\ncrop = [{W}, {H}]\npad_to = [{W}, {H}]\n"
                   "[loop]\nlog_every = 1\nval_every = 0\nckpt_every = 0\n")
    seen: list[list[float]] = []
    handle = register_optimizer_step_pre_hook(
        lambda opt, args, kwargs: seen.append([g["lr"] for g in opt.param_groups]))
    try:
        r = run_cli("train", "--schedule", "gt", "--root", root, "--gt-labels", gt, "--out", base / "run",
                    "--config", cfg, "--preset", "smoke", "--variant", "tiny", "--workers", "0", "--seed", "0")
    finally:
        handle.remove()
        torch.set_num_threads(before)
    assert r.code == 0, r.stderr[-3000:]
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["finished"]
    return {"root": root, "run": base / "run", "summary": summary, "stderr": r.stderr, "lr": seen}


def test_train_applies_the_scheduled_lr_at_every_update(trained):
    want = [expected_lr(s) for s in range(STEPS)]
    assert want == [1e-3] * 5 + [5e-4] * 2 + [2.5e-4]  # the rule above, spelled out
    seen = trained["lr"]
    assert seen == [[lr] * len(seen[0]) for lr in want]
    # the log's lr column says the same ("step k/N ... lr X", k counted from 1 after the update)
    logged = {int(m[1]): float(m[2]) for m in re.finditer(r"step (\d+)/\d+ loss \S+ lr (\S+)", trained["stderr"])}
    assert logged == {s + 1: pytest.approx(lr, rel=1e-3) for s, lr in enumerate(want)}


def test_validation_scores_are_the_outlier_rates_of_the_exported_weights(trained, one_thread):
    from distill import load_checkpoint
    from distill.labels import read_image
    from tests.training._rates import rates

    model, _ = load_checkpoint(trained["run"] / "stage0_gt.pt", variant="tiny")
    model.eval()
    d = trained["root"] / "data_scene_flow" / "training"
    name = "000001_10.png"  # the held-out sequence (the last fifth of two)
    imgs = [read_image(d / cam / f"000001_{t}.png") for cam, t in (("image_2", 10), ("image_3", 10),
                                                                    ("image_2", 11), ("image_3", 11))]
    with torch.no_grad():
        out = model.predict(*(torch.from_numpy(im).permute(2, 0, 1)[None].float() / 255 for im in imgs))
    pred = {"d1": out["d1"][0, 0].numpy(), "d2": out["d2"][0, 0].numpy(),
            "flow": out["flow"][0].permute(1, 2, 0).numpy()}
    assert all(np.isfinite(v).all() for v in pred.values()) and (pred["d1"] >= 0).all() and (pred["d2"] >= 0).all()
    gt = {g: d / g / name for g in ("disp_occ_0", "disp_occ_1", "flow_occ", "disp_noc_0", "disp_noc_1", "flow_noc")}
    want = rates([(gt, pred)])
    val = trained["summary"]["val"]
    assert set(val) == set(want)
    one_pixel = 100.0 / (W * H)  # a single pixel on the outlier threshold may round the other way
    for k, v in want.items():
        assert val[k] == pytest.approx(v, abs=one_pixel), k
    assert 0 < want["SF-all"] < 100 and want["SF-all"] >= max(want["D1-all"], want["D2-all"], want["Fl-all"])
