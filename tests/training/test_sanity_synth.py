"""The tiny DWARF trained briefly on a distill.synth tree lowers its held-out error by a clear margin.

Training pairs: every multiview pair of sequences 0-3 with the synthetic tree's dense GT (training.data.TreeGTPairs);
validation: pairs 00, 03, 06, 09 of sequence 4 (never trained on). Errors: D1 and Fl end-point error over the GT's
valid pixels, and the devkit's D1-all / Fl-all rates (distill.training.validate.evaluate_model).

Measured on the 2 shared cores under load (1 torch thread, seed 0): 60 steps at lr 3e-3 took 52 s and moved
D1 EPE 6.48 → 2.31 px, Fl EPE 7.58 → 5.35 px, D1-all 83.9 → 29.2 %, Fl-all 74.0 → 56.7 %.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.conftest import FULL


def _entries(root, split, seqs):
    from distill.kitti import list_samples

    return [(s.sample_id, {"l1": s.l1, "r1": s.r1, "l2": s.l2, "r2": s.r2}, dict(s.gt))
            for s in list_samples(root, split, seqs)]


def _epe(model, vals) -> tuple[float, float]:
    """Mean D1 |error| and mean flow end-point error (px) over the GT-valid pixels of ``vals``."""
    from distill.training.validate import load_val

    d, f = [], []
    with torch.no_grad():
        for v in vals:
            imgs, gt, _ = load_val(v)
            t = [torch.from_numpy(imgs[k]).permute(2, 0, 1)[None].float() / 255 for k in ("l1", "r1", "l2", "r2")]
            out = model.eval().predict(*t)
            dv, m = gt["disp_occ_0"]
            d.append(np.abs(out["d1"][0, 0].numpy() - dv)[m].mean())
            fv, m = gt["flow_occ"]
            f.append(np.linalg.norm(out["flow"][0].permute(1, 2, 0).numpy() - fv, axis=-1)[m].mean())
    return float(np.mean(d)), float(np.mean(f))


@pytest.mark.slow
def test_tiny_student_learns_disparity_and_flow_on_synthetic_kitti(tmp_path):
    from distill.student import build_student
    from distill.synth import SynthConfig, generate_tree
    from distill.training.data import TrainDataset, TreeGTPairs
    from distill.training.loop import LoopConfig, train
    from distill.training.stages import ScheduleConfig, build_schedule
    from distill.training.validate import ValSample, evaluate_model

    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # 2 threads per process on the 2 shared cores is several times slower
    try:
        root = generate_tree(tmp_path / "kitti", SynthConfig(sequences=5, width=256, height=128, seed=3, frames=12))
        src = TreeGTPairs(_entries(root, "multiview", [0, 1, 2, 3]))
        vals = [ValSample(*e) for e in _entries(root, "multiview", [4])[::3]]
        assert len(src) == 44 and len(vals) == 4
        steps = 300 if FULL else 60
        stages = build_schedule("gt", "smoke", ScheduleConfig(steps=steps, batch=2, crop=(256, 64), pad_to=(256, 64),
                                                               lr0=3e-3))
        torch.manual_seed(0)
        model = build_student("tiny")
        before, rates_before = _epe(model, vals), evaluate_model(model, vals)
        train(model, stages, lambda si, st: TrainDataset(src, st.augment, 0, si), tmp_path / "run",
              LoopConfig(workers=0, ckpt_every=0))
        after, rates_after = _epe(model, vals), evaluate_model(model, vals)
    finally:
        torch.set_num_threads(threads)
    print("EPE D1, Fl before", before, "after", after)
    print("rates before", rates_before, "after", rates_after)
    assert after[0] < 0.8 * before[0], (before, after)  # D1 EPE falls by ≥ 20 % (measured −64 %)
    assert after[1] < 0.8 * before[1], (before, after)  # Fl EPE falls by ≥ 20 % (measured −29 %)
    assert rates_after["D1-all"] < 0.8 * rates_before["D1-all"]  # devkit D1 outliers (measured −65 %)
    assert rates_after["Fl-all"] < 0.9 * rates_before["Fl-all"]  # devkit Fl outliers (measured −23 %)
