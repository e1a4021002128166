"""make demo's set-up (scripts/demo.sh, configs/demo.toml): a shipped start, fine-tuned as the cpu preset's cells.

The demo's Px→Gt run starts from a pre-trained student that never saw an augmented frame; with the paper's KITTI
augmentation switched on, even its GT steps first raised the held-out flow error (docs/reproduce.md, "make demo").
"""

from __future__ import annotations

import re
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def test_demo_starts_from_a_shipped_student():
    from distill.reproduce.presets import student_names
    from distill.student.pretrained import pretrained_path

    found = re.search(r"^INIT=distill/student/pretrained/(\S+)\.pt$", (REPO / "scripts" / "demo.sh").read_text(), re.M)
    assert found, "scripts/demo.sh sets no INIT=distill/student/pretrained/<name>.pt"
    _, record = pretrained_path(found.group(1))  # the file exists and its sha256 is the record's
    assert record["name"] in student_names() and record["pretrain"]["validation"]["convergence"]["converged"]


def test_demo_fine_tunes_as_the_cpu_cells():
    from distill.reproduce.presets import get_preset
    from distill.training.config_file import read_config

    demo = read_config(REPO / "configs" / "demo.toml")["train"]
    cpu = get_preset("cpu").train
    assert (demo.color_p, demo.zoom_p) == (cpu.color_p, cpu.zoom_p) == (0.0, 0.0)
    assert demo.crop == demo.pad_to == cpu.crop == cpu.pad_to and demo.batch == cpu.batch
    assert (demo.ema, demo.ema_warmup) == (cpu.ema, cpu.ema_warmup)
    assert demo.gt_steps / (demo.steps + demo.gt_steps) == cpu.gt_fraction  # the paper's 10k of 50k
