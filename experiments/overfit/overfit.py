"""The training path's bug detector: the tiny student memorises a few samples through the real pipeline.

    .venv/bin/python experiments/overfit/overfit.py [--out DIR] [--steps 200] [--threads 2]

Path under test, exactly as a user runs it: a synthetic KITTI tree → ``distill generate --teacher gt`` (HDF5
shards + Parquet manifest) → ``distill train --schedule gt`` (its plan, the trainer's DataLoader with a worker
process, the augmentation, the KITTI loss, Adam and the LR schedule) → the exported weights → ``predict`` on
the *un-augmented* training samples, scored against their GT (mean end-point errors over the GT's valid pixels,
and the devkit's outlier rates).

Cases (each a fresh run from the same random initialisation):

======================  =======  =============================================  ====================
case                    samples  augmentation                                   bar
======================  =======  =============================================  ====================
one                     1        none (crop = image, colour and zoom off)       D1, D2 ≤ 0.5 px, Fl ≤ 1 px
four                    4        none                                           the same
one-augmented           1        every one on: random crop, colour, zoom        each EPE falls ≥ 5×
======================  =======  =============================================  ====================

A misaligned label, a wrong sign or scale in the augmentation or the loader, a loss on the wrong channels or an
optimiser that never sees the scheduled LR makes a case miss its bar. tests/training/test_overfit.py runs the
``one`` case in the suite; this script prints all three as JSON with the machine (figures: docs/training.md).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

IMAGE = (128, 64)  # (W, H) of the tree: the crop itself when augmentation is off
AUG_IMAGE = (192, 64)  # wider than the 128×64 crop, so the random crop moves


@dataclass(frozen=True)
class Case:
    name: str
    samples: int
    augment: bool
    steps: int
    lr: float = 1e-3
    batch: int = 1

    def bar(self, before: dict, after: dict) -> bool:
        if self.augment:
            return all(after[k] * 5 <= before[k] for k in ("d1", "d2", "flow"))
        return after["d1"] <= 0.5 and after["d2"] <= 0.5 and after["flow"] <= 1.0


CASES = {
    "one": Case("one", 1, False, 200),
    "four": Case("four", 4, False, 300, batch=2),
    "one-augmented": Case("one-augmented", 1, True, 1200, batch=4),
}


def _tree(out: Path, samples: int, size: tuple[int, int]) -> Path:
    from distill.synth import SynthConfig, generate_tree

    root = out / f"kitti_{samples}_{size[0]}x{size[1]}"
    if not (root / "SYNTH.json").exists():  # one training pair per sequence (10→11) + one held-out sequence
        generate_tree(root, SynthConfig(sequences=samples + 1, width=size[0], height=size[1], seed=5, frames=12))
    return root


def _schedule(case: Case, size: tuple[int, int]):
    """The [train] knobs of ``case`` (distill.training.stages.ScheduleConfig)."""
    from distill.training.stages import ScheduleConfig

    colour_zoom = 0.5 if case.augment else 0.0
    return ScheduleConfig(steps=case.steps, batch=case.batch, crop=IMAGE, pad_to=size, lr0=case.lr,
                          color_p=colour_zoom, zoom_p=colour_zoom)


def errors(model, samples) -> dict:
    """Mean |D1|, |D2| and flow end-point errors (px) over the GT-valid pixels, pooled over ``samples``,
    and the devkit outlier rates (%)."""
    import torch

    from distill.labels.shard import IMAGE_KEYS
    from distill.training.validate import evaluate_model, load_val

    sums = {"d1": [0.0, 0], "d2": [0.0, 0], "flow": [0.0, 0]}
    model.eval()
    with torch.no_grad():
        for s in samples:
            imgs, gt, _ = load_val(s)
            t = [torch.from_numpy(imgs[k]).permute(2, 0, 1)[None].float() / 255 for k in IMAGE_KEYS]
            out = model.predict(*t)
            for key, folder in (("d1", "disp_occ_0"), ("d2", "disp_occ_1")):
                v, m = gt[folder]
                e = np.abs(out[key][0, 0].numpy() - v)[m]
                sums[key][0] += float(e.sum())
                sums[key][1] += e.size
            v, m = gt["flow_occ"]
            e = np.linalg.norm(out["flow"][0].permute(1, 2, 0).numpy() - v, axis=-1)[m]
            sums["flow"][0] += float(e.sum())
            sums["flow"][1] += e.size
    epe = {k: s / max(n, 1) for k, (s, n) in sums.items()}
    rates = evaluate_model(model, samples)
    return {**{k: round(v, 4) for k, v in epe.items()},
            **{k: round(rates[k], 3) for k in ("D1-all", "D2-all", "Fl-all")}}


def run_case(case: Case, out: Path, log=None) -> dict:
    """Train ``case`` through generate + train and score it; returns before/after errors and the verdict."""
    import torch

    from distill.generate import GenerateConfig, generate
    from distill.kitti import list_samples
    from distill.student import build_student
    from distill.student.checkpoint import load_checkpoint
    from distill.training.plan import TrainRequest, make_plan
    from distill.training.run import run
    from distill.training.validate import ValSample

    size = AUG_IMAGE if case.augment else IMAGE
    root = _tree(out, case.samples, size)
    gt = out / f"gt_{case.samples}_{size[0]}x{size[1]}"
    train_seqs = tuple(range(case.samples))
    res = generate(GenerateConfig(root=root, split="training", teacher="gt", out=gt, workers=0), quiet=True)
    assert res.failed == 0, res.errors
    run_dir = out / f"run_{case.name}"
    req = TrainRequest(schedule="gt", out=run_dir, root=root, gt_labels=gt, variant="tiny", preset="smoke",
                       train=_schedule(case, size), loop={"log_every": 50, "ckpt_every": 0, "val_every": 0},
                       train_sequences=train_seqs,
                       val_sequences=(case.samples,), workers=1, images="kitti", seed=0)
    samples = [ValSample(s.sample_id, {"l1": s.l1, "r1": s.r1, "l2": s.l2, "r2": s.r2}, dict(s.gt))
               for s in list_samples(root, "training", train_seqs)]
    torch.manual_seed(0)  # distill.training.run builds the model after the same call: this is its initialisation
    before = errors(build_student("tiny"), samples)
    t0 = time.perf_counter()
    run(make_plan(req), log=log or (lambda s: None))
    seconds = time.perf_counter() - t0
    model, _ = load_checkpoint(run_dir / "stage0_gt.pt", variant="tiny")
    after = errors(model, samples)
    return {"case": case.name, "samples": case.samples, "augment": case.augment, "steps": case.steps,
            "batch": case.batch, "lr0": case.lr, "image": list(size), "crop": list(IMAGE), "train_seconds":
            round(seconds, 1), "before": before, "after": after,
            "fall": {k: round(before[k] / max(after[k], 1e-9), 2) for k in ("d1", "d2", "flow")},
            "passes": case.bar(before, after)}


def main() -> None:
    import tempfile

    import torch

    from distill.machine import machine

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=None, help="work folder (default: a temporary one)")
    ap.add_argument("--cases", default=",".join(CASES), help="comma-separated: " + ", ".join(CASES))
    ap.add_argument("--threads", type=int, default=torch.get_num_threads())
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    out = args.out or Path(tempfile.mkdtemp(prefix="overfit_"))
    results = []
    for name in args.cases.split(","):
        r = run_case(CASES[name], out)
        print(json.dumps(r), file=sys.stderr, flush=True)
        results.append(r)
    print(json.dumps({"machine": machine(), "threads": args.threads, "cases": results}, indent=1))


if __name__ == "__main__":
    main()
