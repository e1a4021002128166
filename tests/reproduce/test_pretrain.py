"""distill.reproduce.prepare.pretrain: the translations alone (steps 0) give a validated student of their own."""

from __future__ import annotations

import json

import pytest

from distill.labels.errors import ConfigError
from distill.reproduce.prepare import ensure_tree, pretrain
from distill.reproduce.presets import Pretrain
from distill.synth import SynthConfig
from distill.training.curves import CURVE, read_curve

TREE = SynthConfig(sequences=2, width=192, height=64, seed=31, frames=12)


def test_translations_alone_are_the_validated_stage(tmp_path, one_thread):
    ensure_tree(tmp_path / "tree", TREE, lambda _: None)
    cfg = Pretrain(TREE, steps=0, lr0=1e-3, batch=2, crop=(128, 64), match_steps=3, match_crop=(128, 64))
    info = pretrain(tmp_path / "tree", tmp_path / "pre", "tiny", cfg, "cpu", 0, lambda _: None,
                    heldout=(1,), val_every=2)
    curve = read_curve(tmp_path / "pre" / CURVE)
    # the match stage is the only one: its curve has step 2 and the end, and the run's record ends there
    assert [(r["stage_name"], r["step"]) for r in curve] == [("match", 2), ("match", 3)]
    assert info["validation"]["last"]["step"] == 3 and info["validation"]["pairs"] == 3  # every 4th of 11 pairs
    assert info["validation"]["convergence"]["tail_from"] == 2
    assert (tmp_path / "pre" / "init.pt").is_file()
    assert json.loads((tmp_path / "pre" / "info.json").read_text())["match_steps"] == 3
    assert pretrain(tmp_path / "tree", tmp_path / "pre", "tiny", cfg, "cpu", 0, print)["trained_now"] is False


def test_a_pretraining_of_no_steps_is_refused(tmp_path):
    ensure_tree(tmp_path / "tree", TREE, lambda _: None)
    with pytest.raises(ConfigError, match="needs steps or match_steps"):
        pretrain(tmp_path / "tree", tmp_path / "pre", "tiny", Pretrain(TREE, steps=0), "cpu", 0, print)
