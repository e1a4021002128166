"""raft / raft-small: parameter counts, exactness against princeton-vl/RAFT's own outputs (tests/data/raft), the
checkpoint import (princeton-vl and torchvision layouts, refusals), the no-weights refusal, generate and flow-stereo."""

from __future__ import annotations

import json
import re

import numpy as np
import pytest
import torch

from distill.labels.errors import ConfigError, DataError
from distill.teachers.raft.teacher import RaftSmallTeacher, RaftTeacher
from distill.teachers.raft.weights import build
from distill.teachers.registry import get_teacher
from tests.generate._tree import make_multiview
from tests.teachers import _raft_ref as ref

NAMES = ("raft", "raft-small")
COUNTS = {"raft": 5_257_536, "raft-small": 990_162}


@pytest.fixture(autouse=True)
def _one_thread(one_thread, monkeypatch):
    monkeypatch.delenv("DISTILL_RAFT_WEIGHTS", raising=False)


def upstream_pth(tmp_path, name: str, state: dict | None = None):
    """The seeded state dict in princeton-vl's file layout (torch.save of a DataParallel state dict)."""
    path = tmp_path / f"{name}-upstream.pth"
    torch.save(state if state is not None else ref.seeded_state(ref.key_shapes(name)), path)
    return path


def to_torchvision(state: dict, name: str) -> dict:
    """princeton-vl keys → torchvision's raft_large / raft_small names (duplicate norm copies left out)."""
    small = name == "raft-small"
    rules = [
        (r"^module\.", ""), (r"^fnet\.", "feature_encoder."), (r"^cnet\.", "context_encoder."),
        (r"^(\w+_encoder)\.conv1\.", r"\1.convnormrelu.0."), (r"^(\w+_encoder)\.norm1\.", r"\1.convnormrelu.1."),
        (r"\.(layer\d\.\d)\.conv(\d)\.", r".\1.convnormrelu\2.0."),
        (r"\.(layer\d\.\d)\.norm(\d)\.", r".\1.convnormrelu\2.1."),
        (r"^(\w+_encoder)\.conv2\.", r"\1.conv."),
        (r"^update_block\.encoder\.convc(\d)\.", r"update_block.motion_encoder.convcorr\1.0."),
        (r"^update_block\.encoder\.convf(\d)\.", r"update_block.motion_encoder.convflow\1.0."),
        (r"^update_block\.encoder\.conv\.", "update_block.motion_encoder.conv.0."),
        (r"^update_block\.gru\.conv([zrq])\.", r"update_block.recurrent_block.convgru1.conv\1."),
        (r"^update_block\.gru\.conv([zrq])(\d)\.", r"update_block.recurrent_block.convgru\2.conv\1."),
        (r"^update_block\.mask\.0\.", "mask_predictor.convrelu.0."),
        (r"^update_block\.mask\.2\.", "mask_predictor.conv."),
    ]
    out = {}
    for key, value in state.items():
        if re.search(r"\.layer\d\.0\.norm" + ("4" if small else "3") + r"\.", key):
            continue
        for pattern, repl in rules:
            key = re.sub(pattern, repl, key)
        out[key] = value
    return out


@pytest.mark.parametrize("name", NAMES)
def test_parameter_counts_and_keys(name):
    model = build(name, "meta")
    assert sum(p.numel() for p in model.parameters()) == COUNTS[name]
    rows = ref.key_shapes(name)
    assert len(rows) == {"raft": 179, "raft-small": 106}[name] and all(k.startswith("module.") for k, _, _ in rows)
    assert len(model.state_dict()) == {"raft": 169, "raft-small": 106}[name]
    assert RaftTeacher.describe().parameters == COUNTS["raft"]
    assert RaftSmallTeacher.describe().parameters == COUNTS["raft-small"]


@pytest.mark.parametrize("name", NAMES)
def test_reproduces_the_official_outputs(tmp_path, cli, name):
    """princeton-vl/RAFT's code on the seeded state dict (kitti padding, 4 iterations) vs the teacher loaded
    through `distill teachers import` from the same state dict in the released file layout."""
    out = tmp_path / f"{name}.safetensors"
    res = cli("teachers", "import", name, upstream_pth(tmp_path, name), "--out", out, "--json")
    assert res.code == 0, res.stderr
    report = json.loads(res.stdout)
    assert report["format"] == "princeton-vl" and report["parameters"] == COUNTS[name]
    assert len(report["dropped_duplicates"]) == (10 if name == "raft" else 0)
    teacher = get_teacher(name, weights=str(out), iters=str(ref.ITERS))
    frames = ref.inputs()
    labels = teacher.predict(frames[:1], frames[:1], frames[1:], frames[1:])[0]
    got, want = labels.flow.transpose(2, 0, 1), np.load(ref.DATA / f"{name}_flow.npy")
    assert got.shape == want.shape == (2, 121, 121) and labels.valid["flow"].all()
    assert np.abs(got - want).max() <= 1e-4 * np.abs(want).max()
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4 * np.abs(want).max())


@pytest.mark.parametrize("name", NAMES)
def test_torchvision_layout_loads_the_same_weights(tmp_path, cli, name):
    state = ref.seeded_state(ref.key_shapes(name))
    tv = to_torchvision(state, name)
    assert len(tv) == {"raft": 169, "raft-small": 106}[name]
    tv_path = tmp_path / f"{name}-tv.pth"
    torch.save(tv, tv_path)
    out = tmp_path / "tv.safetensors"
    res = cli("teachers", "import", name, tv_path, "--out", out, "--json")
    assert res.code == 0, res.stderr
    assert json.loads(res.stdout)["format"] == "torchvision"
    a, b = get_teacher(name, weights=str(out)), get_teacher(name, weights=str(upstream_pth(tmp_path, name)))
    for (k, x), (k2, y) in zip(a.model.state_dict().items(), b.model.state_dict().items(), strict=True):
        assert k == k2 and torch.equal(x, y), k


def test_a_wrong_checkpoint_is_refused_in_one_line(tmp_path, cli):
    small = upstream_pth(tmp_path, "raft-small")
    res = cli("teachers", "import", "raft", small, "--out", tmp_path / "x.safetensors")
    assert res.code == 1 and not (tmp_path / "x.safetensors").exists()
    line = res.stderr.strip()
    assert "\n" not in line and "not a raft checkpoint" in line and "missing: " in line and "mis-shaped" in line
    state = ref.seeded_state(ref.key_shapes("raft"))
    state["module.update_block.flow_head.conv2.weight"] = torch.zeros(3, 256, 3, 3)
    del state["module.fnet.conv2.bias"]
    res = cli("teachers", "import", "raft", upstream_pth(tmp_path, "raft", state), "--out", tmp_path / "y.safetensors")
    line = res.stderr.strip()
    assert res.code == 1 and "\n" not in line
    assert "1 missing: fnet.conv2.bias" in line and "update_block.flow_head.conv2.weight [3, 256, 3, 3]" in line
    junk = tmp_path / "junk.pth"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(DataError, match="not a readable PyTorch checkpoint"):
        get_teacher("raft-small", weights=str(junk))


def test_without_weights_it_refuses_and_says_where_to_get_them(tmp_path):
    with pytest.raises(ConfigError, match="download_models.sh") as e:
        get_teacher("raft-small")
    assert "\n" not in str(e.value) and "torchvision" in str(e.value)
    weights = str(upstream_pth(tmp_path, "raft"))
    with pytest.raises(ConfigError, match="iters"):
        get_teacher("raft", weights=weights, iters="0")
    with pytest.raises(ConfigError, match="padding"):
        get_teacher("raft", weights=weights, padding="middle")


def test_teachers_list_shows_raft(cli, tmp_path, monkeypatch):
    res = cli("teachers", "list", "--json")
    rows = {r["name"]: r for r in json.loads(res.stdout)}
    assert rows["raft"]["parameters"] == COUNTS["raft"] and rows["raft-small"]["parameters"] == COUNTS["raft-small"]
    assert not rows["raft"]["weights_available"] and rows["raft"]["status"] == "ok"
    res = cli("teachers", "import", "raft-small", upstream_pth(tmp_path, "raft-small"),
              "--out", tmp_path / "w" / "raft-small.safetensors")
    assert res.code == 0, res.stderr
    monkeypatch.setenv("DISTILL_RAFT_WEIGHTS", str(tmp_path / "w"))
    rows = {r["name"]: r for r in json.loads(cli("teachers", "list", "--json").stdout)}
    assert rows["raft-small"]["weights_available"] and not rows["raft"]["weights_available"]
    table = cli("teachers", "list").stdout
    lines = table.splitlines()
    assert any("raft-small" in x and "990,162" in x and "available" in x for x in lines)
    assert any(x.startswith("│ raft ") and "none: docs/teachers_raft.md" in x for x in lines)


def test_small_images_and_bf16(tmp_path):
    t = get_teacher("raft-small", weights=str(upstream_pth(tmp_path, "raft-small")), iters="1")
    tiny = np.zeros((1, 64, 200, 3), np.uint8)
    with pytest.raises(ConfigError, match="too small"):
        t.predict(tiny, tiny, tiny, tiny)
    frames = ref.inputs()
    fp32 = t.predict(frames[:1], frames[:1], frames[1:], frames[1:])[0].flow
    t16 = get_teacher("raft-small", weights=str(upstream_pth(tmp_path, "raft-small")), iters="1", precision="bf16")
    bf16 = t16.predict(frames[:1], frames[:1], frames[1:], frames[1:])[0].flow
    assert np.isfinite(bf16).all() and np.abs(bf16 - fp32).max() < 0.1 * np.abs(fp32).max() + 0.5
    assert t16.config_hash() != t.config_hash()


def test_generate_with_raft_on_a_synthetic_tree(tmp_path, cli):
    root = make_multiview(tmp_path / "kitti", seqs=1, frames=2, w=128, h=121)
    out = tmp_path / "labels"
    res = cli("generate", "--root", root, "--split", "multiview", "--teacher", "raft", "--out", out,
              "--workers", "0", "--device", "cpu", "--teacher-weights", upstream_pth(tmp_path, "raft"),
              "--teacher-option", "iters=1", "--json")
    assert res.code == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["labelled"] == 1 and summary["failed"] == 0
    res = cli("generate", "--root", root, "--split", "multiview", "--teacher", "raft", "--out", tmp_path / "none",
              "--workers", "0", "--device", "cpu")
    assert res.code == 2 and "download_models.sh" in res.stderr


def test_flow_stereo_with_raft(tmp_path, cli, monkeypatch):
    weights = tmp_path / "w" / "raft.safetensors"
    res = cli("teachers", "import", "raft", upstream_pth(tmp_path, "raft"), "--out", weights)
    assert res.code == 0, res.stderr
    monkeypatch.setenv("DISTILL_RAFT_WEIGHTS", str(tmp_path / "w"))
    assert get_teacher("raft", weights=str(tmp_path / "w")).info().weights_sha256 is not None  # a folder
    t = get_teacher("flow-stereo", flow="raft")
    assert t.info().parameters == COUNTS["raft"] and t.info().weights_loaded
    f = ref.inputs()
    lab = t.predict(f[:1], f[1:], f[1:], f[:1])[0]
    lab.validate()
    assert lab.components() == ("d1", "d2", "flow") and lab.flow.shape == (121, 121, 2)


def test_padding_modes():
    from distill.teachers.raft.model import pad, padding, unpad

    assert padding(375, 1242, "kitti") == (3, 3, 0, 1) and padding(375, 1242, "sintel") == (3, 3, 0, 1)
    assert padding(436, 1024, "kitti") == (0, 0, 0, 4) and padding(436, 1024, "sintel") == (0, 0, 2, 2)
    assert padding(121, 121, "kitti") == (3, 4, 0, 7) and padding(128, 128, "kitti") == (0, 0, 0, 0)
    x = torch.arange(2 * 5 * 7, dtype=torch.float32).view(1, 2, 5, 7)
    pads = padding(5, 7, "sintel")
    y = pad(x, pads)
    assert y.shape == (1, 2, 8, 8) and torch.equal(unpad(y, pads), x) and torch.equal(y[..., 0, 0], x[..., 0, 0])


def test_import_choices_are_the_importable_teachers():
    from distill.cli._choices import ImportTeacher
    from distill.teachers.netdef.names import NETS

    assert {c.value for c in ImportTeacher} == set(NETS) | set(NAMES) | {"raft-stereo", "raft-stereo-realtime"}
