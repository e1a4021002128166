"""`distill demo`'s set-up (distill.reproduce.demo, the packaged recipe train/demo): a shipped start, fine-tuned as
the cpu preset's cells.

The demo's Px→Gt run starts from a pre-trained student that never saw an augmented frame; with the paper's KITTI
augmentation switched on, even its GT steps first raised the held-out flow error (docs/reproduce.md, "make demo").
"""

from __future__ import annotations

import inspect


def test_demo_starts_from_the_default_shipped_student():
    from distill.reproduce.demo import run_demo
    from distill.reproduce.presets import student_names
    from distill.student.pretrained import DEFAULT, entry, pretrained_path

    assert inspect.signature(run_demo).parameters["student"].default is None  # None: the default student
    _, record = pretrained_path(DEFAULT)  # the file exists and its sha256 is the record's
    assert record["name"] == entry(DEFAULT).record in student_names()
    assert record["pretrain"]["validation"]["convergence"]["converged"]


def test_demo_fine_tunes_as_the_cpu_cells():
    from distill.recipes import recipe_path
    from distill.reproduce.presets import get_preset
    from distill.training.config_file import read_config

    demo = read_config(recipe_path("train", "demo"))["train"]
    cpu = get_preset("cpu").train
    assert (demo.color_p, demo.zoom_p) == (cpu.color_p, cpu.zoom_p) == (0.0, 0.0)
    assert demo.crop == demo.pad_to == cpu.crop == cpu.pad_to and demo.batch == cpu.batch
    assert (demo.ema, demo.ema_warmup) == (cpu.ema, cpu.ema_warmup)
    assert demo.gt_steps / (demo.steps + demo.gt_steps) == cpu.gt_fraction  # the paper's 10k of 50k
