"""The shipped students by name: `distill student list`, the one resolver behind --init / --checkpoint, and
distill.load_student."""

from __future__ import annotations

import hashlib
import json

import pytest

from distill.student.pretrained import DEFAULT, HERE, names

OLD = "tiny-synth320-long"  # the default's record name, which committed results and presets use


def test_student_list_json_holds_each_file_s_facts(cli):
    r = cli("student", "list", "--json")
    assert r.code == 0, r.stderr
    listed = json.loads(r.stdout)
    assert [d["name"] for d in listed] == list(names()) and names()[0] == DEFAULT == "tiny-synthetic"
    assert [d["name"] for d in listed if d["default"]] == [DEFAULT]
    for d in listed:
        path = HERE / d["file"]
        assert d["sha256"] == hashlib.sha256(path.read_bytes()).hexdigest()
        assert d["bytes"] == path.stat().st_size
        record = json.loads(path.with_suffix(".json").read_text())
        assert d["scores"] == record["heldout"] and d["recipe"] == record["command"]
        assert d["when"] and "\n" not in d["when"]
        assert (d["scale"]["width"], d["scale"]["height"]) == (record["pretrain"]["synth"]["width"],
                                                               record["pretrain"]["synth"]["height"])
    default = listed[0]
    assert default["aliases"] == [OLD] and default["file"] == f"{OLD}.pt"


def test_student_list_table_names_every_student(cli):
    r = cli("student", "list")
    assert r.code == 0, r.stderr
    for name in (*names(), OLD):
        assert name in r.stdout
    assert "trained at" in r.stdout and "320×128" in r.stdout


def test_every_name_and_alias_resolves_to_its_checked_file():
    from distill.student.pretrained import pretrained_path, records, resolve_checkpoint

    assert set(records()) == {pretrained_path(n)[1]["name"] for n in names()}  # every record has a name
    assert resolve_checkpoint(DEFAULT, "--init") == resolve_checkpoint(OLD, "--init") == HERE / f"{OLD}.pt"
    for name in records():
        assert resolve_checkpoint(name, "--checkpoint") == HERE / f"{name}.pt"


def test_a_path_wins_and_a_missing_one_is_a_data_error(tmp_path, monkeypatch):
    from distill.labels.errors import DataError
    from distill.student.pretrained import resolve_checkpoint

    with pytest.raises(DataError, match="--init"):
        resolve_checkpoint(tmp_path / "absent.pt", "--init")
    monkeypatch.chdir(tmp_path)
    (tmp_path / DEFAULT).write_bytes((HERE / f"{OLD}.pt").read_bytes())  # a file named like a student
    assert resolve_checkpoint(DEFAULT, "--init").resolve() == (tmp_path / DEFAULT).resolve()


@pytest.mark.parametrize("args", [
    ("train", "--schedule", "gt", "--init", "tiny-synthtic"),
    ("predict", "--checkpoint", "tiny-synthtic", "--root", "r"),
])
def test_a_wrong_name_is_one_line_naming_the_option_and_the_names(cli, tmp_path, args):
    r = cli(*args, "--out", tmp_path / "out")
    option = args[3] if args[0] == "train" else args[1]
    assert r.code == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {option} 'tiny-synthtic'"), r.stderr
    assert all(n in lines[0] for n in names())
    assert not (tmp_path / "out").exists()


def test_a_shipped_name_is_a_checkpoint_for_train_and_predict(cli, tmp_path, one_thread):
    from distill.synth import SynthConfig, generate_tree
    from distill.training.plan import TrainRequest, make_plan

    root = generate_tree(tmp_path / "kitti", SynthConfig(sequences=2, width=128, height=64, seed=5, frames=12))
    r = cli("generate", "--root", root, "--split", "training", "--teacher", "gt", "--out", tmp_path / "gt",
            "--workers", "0")
    assert r.code == 0, r.stderr
    for name in (DEFAULT, OLD):
        plan = make_plan(TrainRequest(schedule="gt", out=tmp_path / "run", root=root, gt_labels=tmp_path / "gt",
                                      variant="tiny", preset="smoke", init=name))
        assert plan.request.init == HERE / f"{OLD}.pt"
    r = cli("train", "--schedule", "gt", "--root", root, "--gt-labels", tmp_path / "gt", "--out", tmp_path / "run",
            "--preset", "smoke", "--variant", "tiny", "--init", DEFAULT, "--dry-run")
    assert r.code == 0, r.stderr
    r = cli("predict", "--checkpoint", DEFAULT, "--root", root, "--split", "training", "--sequences", "1",
            "--out", tmp_path / "pred", "--device", "cpu", "--json")
    assert r.code == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1])["written"] == 1
    assert (tmp_path / "pred" / "flow" / "000001_10.png").is_file()


def test_load_student_by_name_or_path_is_ready_for_predict_pair():
    import numpy as np
    import torch

    import distill
    from distill.labels.errors import ConfigError

    model = distill.load_student()
    assert isinstance(model, distill.DWARF) and not model.training
    assert {p.dtype for p in model.parameters()} == {torch.float32}
    for other in (distill.load_student(OLD), distill.load_student(HERE / f"{OLD}.pt")):
        assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(), other.state_dict().values(),
                                                     strict=True))
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (64, 128, 3), dtype=np.uint8) for _ in range(4)]
    pred = distill.predict_pair(model, *images)
    assert pred["d1"].shape == pred["d2"].shape == (64, 128) and pred["flow"].shape == (64, 128, 2)
    with pytest.raises(ConfigError, match="tiny-synthetic"):
        distill.load_student("no-such-student")
