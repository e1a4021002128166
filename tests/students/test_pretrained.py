"""The shipped pre-trained student (students/pretrained/): its file, its record and its held-out error.

The held-out sequence is re-rendered from the recipe's synthetic config (everything in a synthetic tree is a
function of (seed, sequence)), so the check needs nothing but the repository: a file whose weights drifted from
the record, or a recipe that no longer describes the tree the student was validated on, fails here.
"""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

import pytest
import torch

NAME = "tiny-synth320"


def test_shipped_file_matches_its_record():
    from students.pretrained import HERE, names, pretrained_path

    assert NAME in names()
    path, record = pretrained_path(NAME)  # checks the sha256
    assert path.stat().st_size == record["bytes"] <= 8 * 2**20
    assert record["command"] == f"distill reproduce pretrain --student {NAME} --out OUT"
    blob = torch.load(path, weights_only=True)
    assert blob["variant"] == "tiny" and blob["optimizer"] is None and blob["trainer_state"] is None
    assert {v.dtype for v in blob["model"].values() if v.is_floating_point()} == {torch.float16}
    curve = record["curve"]
    assert curve[-1]["global_step"] == record["pretrain"]["steps"]  # the curve ends at the weights' step
    assert json.loads((HERE / f"{NAME}.json").read_text()) == record


def test_a_tampered_file_is_refused(tmp_path, monkeypatch):
    import shutil

    import students.pretrained as pre
    from manifests.errors import DataError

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
def test_heldout_error_of_the_shipped_student(tmp_path, one_thread):
    from distill.kitti import list_samples
    from distill.reproduce.presets import STUDENTS
    from distill.synth.writer import write_sequence
    from students.pretrained import load_pretrained
    from students.validate import ValSample, evaluate_model

    recipe = STUDENTS[NAME]
    seq = recipe.heldout[-1]
    with ThreadPoolExecutor(2) as pool:
        write_sequence(tmp_path, recipe.pretrain.synth, seq, pool)
    vals = [ValSample(s.sample_id, {"l1": s.l1, "r1": s.r1, "l2": s.l2, "r2": s.r2}, dict(s.gt))
            for s in list_samples(tmp_path, "multiview", (seq,))][::4]
    assert len(vals) == 5
    model, record = load_pretrained(NAME)
    rates = evaluate_model(model, vals)
    # the record's figures pool both held-out sequences' 40 pairs; one sequence's 5 pairs stay near them
    assert rates["D1-all"] <= 1.5 * record["heldout"]["D1-all"] + 1.0, (rates, record["heldout"])
    assert rates["Fl-all"] <= 1.5 * record["heldout"]["Fl-all"] + 1.0, (rates, record["heldout"])
