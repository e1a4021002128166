"""The shipped pre-trained students (distill/student/pretrained/): their files, records and held-out errors.

The held-out sequence is re-rendered from the recipe's synthetic config (everything in a synthetic tree is a
function of (seed, sequence)), so the check needs nothing but the repository: a file whose weights drifted from
the record, or a recipe that no longer describes the tree the student was validated on, fails here.
"""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest
import torch

from distill.student.pretrained import records

REPO = Path(__file__).resolve().parents[2]
NAME = "tiny-synth320"  # the shipped student the tampering test copies


def test_every_shipped_student_has_its_recipe():
    from distill.recipes import shipped
    from distill.reproduce.presets import get_preset, student_names

    assert NAME in records() and set(records()) == set(student_names())
    recipes = [*shipped("table2").values(), *(REPO / "experiments" / "tables").glob("*.toml")]
    assert len(recipes) >= 11
    assert {get_preset(str(p)).shipped_init for p in recipes} - {None} <= set(records())


@pytest.mark.parametrize("name", records())
def test_shipped_file_matches_its_record(name):
    from distill.student.pretrained import HERE, pretrained_path

    path, record = pretrained_path(name)  # checks the sha256
    assert path.stat().st_size == record["bytes"] <= 8 * 2**20
    assert record["command"] == f"distill reproduce pretrain --student {name} --out OUT"
    blob = torch.load(path, weights_only=True)
    assert blob["variant"] == "tiny" and blob["optimizer"] is None and blob["trainer_state"] is None
    assert {v.dtype for v in blob["model"].values() if v.is_floating_point()} == {torch.float16}
    from distill.reproduce.presets import student_recipe

    cfg = student_recipe(name).pretrain  # the recipe that rebuilds it is the one that made it
    assert (record["pretrain"]["steps"], record["pretrain"]["batch"], record["pretrain"]["crop"]) == (
        cfg.steps, cfg.batch, list(cfg.crop))
    assert record["pretrain"]["lr0"] == cfg.lr0 and record["pretrain"].get("ema", 0.0) == cfg.ema
    assert record["pretrain"].get("match_steps", 0) == cfg.match_steps
    from distill.student import DwarfConfig, variant_config

    # the network it holds is the one its recipe builds (a variant redefined since is pinned by Pretrain.model)
    assert DwarfConfig.from_dict(blob["config"]) == variant_config(student_recipe(name).variant, **cfg.model)
    curve = record["curve"]
    # the curve ends at the weights' step (of the translations, for a student trained on them alone)
    assert curve[-1]["global_step"] == (record["pretrain"]["steps"] or record["pretrain"]["match_steps"])
    assert json.loads((HERE / f"{name}.json").read_text()) == record
    assert not [s for s in _strings(record) if s.startswith("/") or ":\\" in s]  # no path of the machine it ran on


def _strings(value) -> list[str]:
    """Every string in a JSON value, keys included."""
    if isinstance(value, dict):
        return [s for k, v in value.items() for s in (k, *_strings(v))]
    if isinstance(value, list):
        return [s for v in value for s in _strings(v)]
    return [value] if isinstance(value, str) else []


def test_a_tampered_file_is_refused(tmp_path, monkeypatch):
    import shutil

    import distill.student.pretrained as pre
    from distill.labels.errors import DataError

    for f in (f"{NAME}.pt", f"{NAME}.json"):
        shutil.copy(pre.HERE / f, tmp_path / f)
    with open(tmp_path / f"{NAME}.pt", "r+b") as f:
        f.seek(-100, 2)
        byte = f.read(1)
        f.seek(-100, 2)
        f.write(bytes([byte[0] ^ 1]))
    monkeypatch.setattr(pre, "HERE", tmp_path)
    with pytest.raises(DataError, match="sha256"):
        pre.pretrained_path(NAME)


@pytest.mark.slow
@pytest.mark.parametrize("name", records())
def test_heldout_error_of_the_shipped_student(name, tmp_path, one_thread):
    from distill.kitti import list_samples
    from distill.reproduce.presets import student_recipe
    from distill.student.pretrained import load_pretrained
    from distill.synth.writer import write_sequence
    from distill.training.validate import ValSample, evaluate_model

    recipe = student_recipe(name)
    seq = recipe.heldout[-1]
    with ThreadPoolExecutor(2) as pool:
        write_sequence(tmp_path, recipe.pretrain.synth, seq, pool)
    vals = [ValSample(s.sample_id, {"l1": s.l1, "r1": s.r1, "l2": s.l2, "r2": s.r2}, dict(s.gt))
            for s in list_samples(tmp_path, "multiview", (seq,))][::4]
    assert len(vals) == 5
    model, record = load_pretrained(name)
    rates = evaluate_model(model, vals)
    # the record's figures pool both held-out sequences' 40 pairs; one sequence's 5 pairs stay near them
    assert rates["D1-all"] <= 1.5 * record["heldout"]["D1-all"] + 1.0, (rates, record["heldout"])
    assert rates["Fl-all"] <= 1.5 * record["heldout"]["Fl-all"] + 1.0, (rates, record["heldout"])
    # does it look at R1, L2 and R2? (distill.student.views: 0 matched, 1 ignored). The students of the official
    # formulation read L1 alone; the one taught to match first must keep using its other views.
    from distill.student.views import view_reliance
    from distill.training.validate import load_val

    views = view_reliance(model, [load_val(v)[0] for v in vals])
    if recipe.pretrain.match_steps:
        assert views["static_flow"] < 0.6 and views["same_view_d1"] < 0.95, views
    else:
        assert views["static_flow"] > 0.95 and views["same_view_d1"] > 0.95, views
