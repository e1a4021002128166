"""`distill demo OUT`: the main job end to end on the embedded synthetic data, CPU only, no download.

    from distill.reproduce.demo import run_demo
    result = run_demo(Path("demo_out"))      # progress lines on stderr; result.scores: devkit rates in %

Nine steps, each a library call, each line of progress naming the step ("== 3/9 ..."):

1. a synthetic KITTI tree (4 sequences, 320×128, 21 frames; dense GT for every pair)  → OUT/kitti
2. what discovery finds in it
3. the OpenCV teacher labels the multiview pairs of sequences 0–2 (dask, 1 worker)      → OUT/labels/proxies
4. the KITTI GT (pair 10→11) into the same format                                      → OUT/labels/gt
5. the proxies' stats, integrity and quality against the synthetic GT
6. Px→Gt fine-tuning of a shipped student (default ``tiny-synthetic``) with the packaged recipe
   ``train/demo`` (distill/recipes/train/demo.toml), validated on the held-out sequence 3  → OUT/run
7. its predictions of the held-out sequence in the KITTI submission layout               → OUT/pred
8. their devkit-exact scores
9. the picture of the held-out pair (`distill show`): GT, prediction, devkit error      → OUT/panel_000003.png

Every step resumes: a second run on the same OUT finds the tree, the labels and the run finished and redoes
only the prediction, the scores and the panel. Seeds are fixed (the tree's 0, the run's 0), so two runs on the
same machine reach the same scores.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from distill.labels.errors import ConfigError, DataError

STEPS = 9
TRAIN_SEQUENCES = (0, 1, 2)  # the proxies' sequences; the plan holds out the tree's last one (3) for validation
SCORES = {"D1-all": "disp_occ_0", "D2-all": "disp_occ_1", "Fl-all": "flow_occ", "SF-all": "scene_flow_occ",
          "D1-noc": "disp_noc_0", "D2-noc": "disp_noc_1", "Fl-noc": "flow_noc", "SF-noc": "scene_flow_noc"}


@dataclass(frozen=True)
class DemoResult:
    out: Path
    checkpoint: Path  # the final stage's weights (OUT/run/stage1_gt.pt)
    val: list[dict]  # the run's learning curve (OUT/run/val.jsonl): rates in % per validation
    scores: dict[str, float]  # the devkit's rates of OUT/pred in % (D1-all, ..., SF-noc)
    panel: Path
    seconds: float  # wall time of the whole demo

    def to_dict(self) -> dict:
        return {"out": str(self.out), "checkpoint": str(self.checkpoint), "val": self.val, "scores": self.scores,
                "panel": str(self.panel), "seconds": round(self.seconds, 1)}


def run_demo(out: Path | str, student: str | Path | None = None, log: Callable[[str], None] | None = None,
             ) -> DemoResult:
    """Run the nine steps into ``out`` (created; resumed when it holds an earlier demo).

    Args:
        student: the start of the fine-tuning, a shipped student's name or a checkpoint's path (default: the
            default shipped student, ``tiny-synthetic``).
        log: receives the progress lines (default: stderr).
    Raises ConfigError (exit 2: an OUT that cannot be a folder, an unknown student) or DataError (exit 1: a step
    whose output is broken: failed labels, a label set that does not verify, an unusable tree).
    """
    import distill.checks as _checks
    from distill.student.pretrained import DEFAULT, resolve_checkpoint

    log = log or (lambda s: print(s, file=sys.stderr, flush=True))
    out = _checks.out_dir(Path(out), "OUT")
    start = DEFAULT if student is None else student
    init = resolve_checkpoint(start, "--student")  # before the first step: a refusal costs nothing
    t0 = time.perf_counter()
    step = _Steps(log)
    kitti, proxies, gt = out / "kitti", out / "labels" / "proxies", out / "labels" / "gt"

    step("synthetic KITTI tree (4 sequences, 320x128, 21 frames; dense GT for every pair)")
    _synth(kitti, log)
    step("what discovery finds")
    _splits(kitti, log)
    step("OpenCV teacher labels the multiview pairs of the training sequences 0-2 (dask, 1 worker)")
    _generate(kitti, "multiview", "opencv", proxies, TRAIN_SEQUENCES, workers=1, log=log)
    step("KITTI GT (pair 10->11) into the same format")
    _generate(kitti, "training", "gt", gt, None, workers=0, log=log)
    step("the labels: stats, integrity, and their quality against the synthetic GT")
    _inspect(proxies, log)
    from distill.recipes import recipe_path
    from distill.training.config_file import read_config

    recipe = read_config(recipe_path("train", "demo"))
    step(f"fine-tune the pre-trained tiny student ({start}): {recipe['train'].steps} steps on the proxies, then "
         f"{recipe['train'].gt_steps} on GT (recipe train/demo; validation on the held-out sequence)")
    plan = _train(kitti, proxies, gt, out / "run", init, recipe, log)
    ckpt = out / "run" / f"stage{len(plan.stages) - 1}_{plan.stages[-1].name}.pt"  # the last stage's export
    val_seq = plan.val_sequences[-1]
    step(f"predict the held-out sequence in the KITTI submission layout ({ckpt})")
    _predict(ckpt, kitti, plan.val_sequences, out / "pred", log)
    step("devkit-exact evaluation")
    gt_dir = kitti / "data_scene_flow" / "training"
    scores = _evaluate(gt_dir, out / "pred", log)
    step("a picture: images, flow, disparity and error maps")
    panel = _show(gt_dir, out / "pred", val_seq, out / f"panel_{val_seq:06d}.png", log)
    from distill.training.curves import CURVE, read_curve

    result = DemoResult(out, ckpt, read_curve(out / "run" / CURVE), scores, panel, time.perf_counter() - t0)
    log(f"\ndemo finished in {result.seconds:.0f} s: {out} (labels/, run/, pred/, {panel.name})")
    return result


class _Steps:
    """The progress line of each step: ``== i/9 what it does``, after a blank line as the steps' output ends."""

    def __init__(self, log: Callable[[str], None]) -> None:
        self.log, self.i = log, 0

    def __call__(self, what: str) -> None:
        self.i += 1
        self.log(f"\n== {self.i}/{STEPS} {what}")


def _synth(root: Path, log) -> None:
    """The demo tree (distill.synth preset demo, seed 0, 21 frames); kept when it exists with this config."""
    from distill.synth import PRESETS, generate_tree, read_meta

    cfg = dataclasses.replace(PRESETS["demo"], seed=0, frames=21)
    meta = read_meta(root) if root.is_dir() else None
    if meta is not None and meta.get("config") == dataclasses.asdict(cfg):
        log(f"{root}: already complete for this configuration (nothing to do)")
        return
    if root.is_dir() and any(root.iterdir()):
        raise ConfigError(f"{root}: not empty and not the demo's tree; choose another OUT")
    t0 = time.perf_counter()
    generate_tree(root, cfg, progress=lambda i, n: log(f"synth: sequence {i}/{n} done "
                                                       f"({time.perf_counter() - t0:.1f} s)"))
    log(f"wrote {cfg.sequences} sequence(s) of {cfg.frames} frames at {cfg.width}x{cfg.height} to {root}")


def _splits(root: Path, log) -> None:
    """One line per split; DataError when a sample is unusable (every later step needs them all)."""
    from distill.kitti import discover

    d = discover(root)
    for split in d.splits:
        s = d.summary(split)
        log(f"{split}: {s['samples']} samples ({s['usable']} usable), sequences {len(s['sequences'])}, "
            f"{s['with_gt']} with GT")
    if d.problems:
        raise DataError(root, f"{len(d.problems)} problem(s) in the tree, first: {d.problems[0]}")


def _generate(root: Path, split: str, teacher: str, out: Path, sequences, workers: int, log) -> None:
    """``distill generate`` with its defaults (batch 1, 20 samples per shard, CPU); DataError on failed samples."""
    from distill.generate import GenerateConfig, generate

    cfg = GenerateConfig(root=root, split=split, teacher=teacher, out=out, sequences=sequences, workers=workers,
                         device="cpu")
    res = generate(cfg)
    if res.nothing_to_do and not res.failed:
        log(f"nothing to do: all {res.plan['samples']} samples of {split} are labelled in {out}")
    else:
        log(f"labelled {res.done} samples ({res.failed} failed) into {res.plan['shards']} shards, "
            f"{res.written / 1e6:.1f} MB in {res.seconds:.1f} s")
    if res.failed:
        raise DataError(out, f"{res.failed} samples failed, first: {res.errors[0]}")


def _inspect(labels: Path, log) -> None:
    """``manifest stats``, ``verify`` and ``quality`` in a few lines each; DataError when verify fails."""
    from distill.generate.inspect import stats, verify
    from distill.generate.quality import quality

    s = stats(labels)
    valid = ", ".join(f"{k} {100 * c['valid_fraction_mean']:.1f} %" for k, c in s["components"].items())
    log(f"{labels}: {s['samples']} samples ({s['ok']} ok, {s['failed']} failed) in {s['shards']} shard(s), "
        f"{s['bytes'] / 1e6:.1f} MB; valid (mean): {valid}")
    v = verify(labels)
    for p in v["problems"]:
        log(f"problem: {p}")
    log(f"{'ok' if v['ok'] else 'FAILED'}: {v['samples']} samples, {v['shards']} shards, "
        f"{len(v['problems'])} problems")
    if not v["ok"]:
        raise DataError(labels, f"the label set does not verify: {v['problems'][0]}")
    q = quality(labels)
    for r in q["results"]:
        log(f"{r['source']} {r['metric']:<15}: all {100 * r['all']:.2f} %, bg {100 * r['bg']:.2f} %, "
            f"fg {100 * r['fg']:.2f} %, density {100 * r['density']:.2f} %")
    scored = ", ".join(f"{n} of {src}" for src, n in sorted(q["scored"].items()))
    log(f"outlier rates in % of the GT pixels (> 3 px and > 5 %) as the devkit counts them; samples scored: {scored}")


def _train(root: Path, proxies: Path, gt: Path, run: Path, init: Path, recipe: dict, log):
    """``distill train --schedule px-then-gt --preset smoke --variant tiny --config <train/demo> --init INIT
    --workers 1 --device cpu --resume``, ``recipe`` being the config file read; returns the plan."""
    from distill.training.image_tree import check_image_tree
    from distill.training.plan import TrainRequest, make_plan
    from distill.training.run import run as train_run

    fields = {**recipe, "schedule": "px-then-gt", "preset": "smoke",
              "variant": "tiny", "init": init, "root": root, "labels": proxies, "gt_labels": gt}
    plan = make_plan(TrainRequest(**fields, out=run, resume=True, device="cpu", images="auto", workers=1))
    check_image_tree(plan)
    result = train_run(plan, log=log)
    if result["val"]:  # empty when a finished run was resumed
        log("finished: validation " + ", ".join(f"{k} {v:.2f} %" for k, v in result["val"].items()
                                                if k.endswith("-all")))
    return plan


def _predict(ckpt: Path, root: Path, sequences, out: Path, log) -> None:
    from distill.student.predict import predict_split

    s = predict_split(ckpt, root, "training", out, sequences=sequences, device="cpu", precision="fp32")
    log(f"wrote {s.written} predictions ({s.variant}, {s.device}, {s.precision}, "
        f"{s.seconds_per_sample:.3f} s/sample) to {s.out}")
    if s.failed:
        raise DataError(out, f"{len(s.failed)} pairs failed, first: {s.failed[0]}")


def _evaluate(gt_dir: Path, pred: Path, log) -> dict[str, float]:
    """The devkit's rates of ``pred`` in % (obj_map beside the GT for the bg/fg split)."""
    from distill.metrics import evaluate_dirs

    obj_map = gt_dir / "obj_map" if (gt_dir / "obj_map").is_dir() else None
    result = evaluate_dirs(gt_dir, pred, obj_map)
    scores = {name: 100 * result.rates(metric)["all"] for name, metric in SCORES.items()}
    log(f"{pred} vs {gt_dir} ({len(result.sequences)} images), outliers in % of the GT pixels (> 3 px and > 5 %):")
    log("  " + ", ".join(f"{k} {v:.4f} %" for k, v in scores.items()))
    return scores


def _show(gt_dir: Path, pred: Path, seq: int, png: Path, log) -> Path:
    from distill.viz.figure import save_png
    from distill.viz.sample import sample_from_files
    from distill.viz.sample_figure import metrics_line, sample_figure

    sample = sample_from_files(gt_dir, seq, pred)
    drawn = sample_figure(sample)
    save_png(drawn.fig, png, description=drawn.title)
    log(f"wrote {png}: GT, prediction and devkit error of D1, D2 and Fl; {metrics_line(sample.metrics)}")
    return png
