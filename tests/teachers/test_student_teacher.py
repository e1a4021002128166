"""distill.teachers.student: a shipped student labels a synthetic sequence through `distill generate`.

The sequence is one of the student's own held-out sequences, re-rendered from its recipe (as
tests/student/test_pretrained.py), so the labels' quality against the synthetic dense GT is the student's.
"""

from __future__ import annotations

import json
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

TEACHER = "distill.teachers.student:StudentTeacher"
NAME = "tiny-synth320-long"


@pytest.fixture(scope="module")
def heldout_tree(tmp_path_factory):
    from distill.reproduce.presets import student_recipe
    from distill.synth.writer import write_sequence

    recipe = student_recipe(NAME)
    root = tmp_path_factory.mktemp("tree")
    with ThreadPoolExecutor(2) as pool:
        write_sequence(root, recipe.pretrain.synth, recipe.heldout[-1], pool)
    return root, recipe.heldout[-1]


def test_labels_are_the_students_predictions_and_score_as_its_record(cli, heldout_tree, tmp_path, one_thread):
    from distill.kitti import list_samples
    from distill.labels.codec import DISP_SCALE, FLOW_SCALE
    from distill.labels.store import LabelStore
    from distill.student.inference import predict_pair
    from distill.student.pretrained import load_pretrained

    root, seq = heldout_tree
    out = tmp_path / "labels"
    r = cli("generate", "--root", root, "--split", "multiview", "--teacher", TEACHER, "--teacher-option",
            f"weights={NAME}", "--sequences", str(seq), "--out", out, "--workers", "0")
    assert r.code == 0, r.stderr
    store = LabelStore(out)
    samples = list_samples(root, "multiview", (seq,))
    assert len(store.ids()) == len(samples) == 20
    model, record = load_pretrained(NAME)
    first = samples[0]
    want = predict_pair(model, first.l1, first.r1, first.l2, first.r2)
    got = store.read(first.sample_id)
    step = {"d1": 1 / DISP_SCALE, "d2": 1 / DISP_SCALE, "flow": 1 / FLOW_SCALE}
    for c in ("d1", "d2", "flow"):  # the shards hold the network's values to the codec's step, dense
        np.testing.assert_allclose(got.get(c), want[c], rtol=0, atol=step[c] / 2 + 1e-6)
        assert got.valid[c].all()
    q = cli("manifest", "quality", out, "--json")
    assert q.code == 0, q.stderr
    rates = {x["metric"]: x for x in json.loads(q.stdout)["results"]}
    # one held-out sequence of the record's two (its 20 pairs; the record pools 80): near the record's rates
    assert rates["disp_occ_0"]["density"] == rates["flow_occ"]["density"] == 1.0
    assert 100 * rates["disp_occ_0"]["all"] <= 1.5 * record["heldout"]["D1-all"] + 1.0
    assert 100 * rates["flow_occ"]["all"] <= 1.5 * record["heldout"]["Fl-all"] + 1.0


def test_weights_are_required_and_checked(cli, heldout_tree, tmp_path):
    root, seq = heldout_tree
    base = ("generate", "--root", root, "--split", "multiview", "--teacher", TEACHER, "--sequences", str(seq),
            "--out", tmp_path / "x", "--workers", "0")
    none = cli(*base)
    assert none.code == 2 and "needs weights=" in none.stderr and "Traceback" not in none.stderr
    missing = cli(*base, "--teacher-option", f"weights={tmp_path / 'absent.pt'}")
    assert missing.code == 1 and "absent.pt" in missing.stderr and "Traceback" not in missing.stderr
    assert not (tmp_path / "x").exists() or not any((tmp_path / "x").rglob("*.h5"))


def test_the_config_hash_names_the_weights():
    from distill.student.pretrained import pretrained_path
    from distill.teachers.student import StudentTeacher

    a, b = StudentTeacher(weights=NAME), StudentTeacher(weights="tiny-synth320-match")
    assert a.config_hash() != b.config_hash() and a.config_hash() == StudentTeacher(weights=NAME).config_hash()
    assert a.info().weights_sha256 == pretrained_path(NAME)[1]["sha256"]


def test_it_labels_at_the_students_scale_unless_told_native():
    """On frames 2× the student's 320×128 the auto labels are its outputs at 320 wide, resized back (×2 px)."""
    from distill.student.inference import predict_pair
    from distill.teachers.student import StudentTeacher

    rng = np.random.default_rng(1)
    imgs = [rng.integers(0, 256, (1, 256, 640, 3), dtype=np.uint8) for _ in range(4)]
    auto, native = StudentTeacher(weights=NAME), StudentTeacher(weights=NAME, scale="native")
    assert auto.scale == "auto" and (auto.model.trained_scale.width, auto.model.trained_scale.height) == (320, 128)
    got_auto, got_native = auto.predict(*imgs)[0], native.predict(*imgs)[0]
    want_auto = predict_pair(auto.model, *(x[0] for x in imgs), scale="auto")
    np.testing.assert_allclose(got_auto.d1, np.clip(want_auto["d1"], 0, None), atol=1e-5)
    assert got_auto.d1.shape == got_native.d1.shape == (256, 640)
    assert not np.allclose(got_auto.d1, got_native.d1)
    assert auto.config_hash() != native.config_hash()
    with pytest.raises(Exception, match="--scale must be one of auto, native"):
        StudentTeacher(weights=NAME, scale="half")
