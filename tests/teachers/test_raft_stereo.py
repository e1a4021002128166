"""raft-stereo / raft-stereo-realtime: parameter counts, exactness against princeton-vl/RAFT-Stereo's own outputs
(tests/data/raft_stereo), the checkpoint import and its refusals, the disparity sign and padding, and generate."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from distill.labels.errors import ConfigError
from distill.teachers.raft.stereo_model import min_width, stereo_padding
from distill.teachers.raft.stereo_teacher import RaftStereoRealtimeTeacher, RaftStereoTeacher
from distill.teachers.raft.weights import build
from distill.teachers.registry import get_teacher
from tests.generate._tree import make_multiview
from tests.teachers import _raft_ref as ref

NAMES = ("raft-stereo", "raft-stereo-realtime")
COUNTS = {"raft-stereo": 11_116_176, "raft-stereo-realtime": 9_865_568}
ENTRIES = {"raft-stereo": 337, "raft-stereo-realtime": 309}  # in the released layout, 20 duplicate norm copies each


@pytest.fixture(autouse=True)
def _one_thread(one_thread, monkeypatch):
    monkeypatch.delenv("DISTILL_RAFT_WEIGHTS", raising=False)


def upstream_pth(tmp_path, name: str, state: dict | None = None):
    """The seeded state dict in princeton-vl's file layout (torch.save of a DataParallel state dict)."""
    path = tmp_path / f"{name}-upstream.pth"
    torch.save(state if state is not None else ref.seeded_state(ref.key_shapes(name)), path)
    return path


@pytest.mark.parametrize("name", NAMES)
def test_parameter_counts_and_keys(name):
    model = build(name, "meta")
    assert sum(p.numel() for p in model.parameters()) == COUNTS[name]
    rows = ref.key_shapes(name)
    assert len(rows) == ENTRIES[name] and all(k.startswith("module.") for k, _, _ in rows)
    assert len(model.state_dict()) == ENTRIES[name] - 20
    assert RaftStereoTeacher.describe().parameters == COUNTS["raft-stereo"]
    assert RaftStereoRealtimeTeacher.describe().parameters == COUNTS["raft-stereo-realtime"]
    # the realtime model never runs gru32, cnet.layer5 or cnet.outputs32, which its file holds
    unused = sum(p.numel() for k, p in model.named_parameters()
                 if k.startswith(("update_block.gru32.", "cnet.layer5.", "cnet.outputs32.")))
    if name == "raft-stereo-realtime":
        assert COUNTS[name] - unused == 8_077_152


@pytest.mark.parametrize("name", NAMES)
def test_reproduces_the_official_outputs(tmp_path, cli, name):
    """princeton-vl/RAFT-Stereo's code on the seeded state dict (padded to 64×160, 4 or 7 iterations) vs the teacher
    loaded through `distill teachers import` from the same state dict in the released file layout."""
    out = tmp_path / f"{name}.safetensors"
    res = cli("teachers", "import", name, upstream_pth(tmp_path, name), "--out", out, "--json")
    assert res.code == 0, res.stderr
    report = json.loads(res.stdout)
    assert report["format"] == "princeton-vl" and report["parameters"] == COUNTS[name]
    assert len(report["dropped_duplicates"]) == 20
    assert all(".norm3." in k for k in report["dropped_duplicates"])
    teacher = get_teacher(name, weights=str(out), iters=str(ref.STEREO_ITERS[name]))
    pair = ref.stereo_pair()
    got = teacher.disparity(pair[:1], pair[1:])[0]
    want = -np.load(ref.STEREO_DATA / f"{name}_flow.npy")  # upstream's x-flow is the negative disparity
    assert got.shape == want.shape == (60, 130)
    assert np.abs(got - want).max() <= 1e-4 * np.abs(want).max()
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-4 * np.abs(want).max())


def test_a_wrong_checkpoint_is_refused_in_one_line(tmp_path, cli):
    realtime = upstream_pth(tmp_path, "raft-stereo-realtime")
    res = cli("teachers", "import", "raft-stereo", realtime, "--out", tmp_path / "x.safetensors")
    assert res.code == 1 and not (tmp_path / "x.safetensors").exists()
    line = res.stderr.strip()
    assert "\n" not in line and "not a raft-stereo checkpoint (317 tensors expected)" in line
    assert "missing: " in line and "fnet.conv1.weight" in line and "unexpected: conv2.0.conv1.weight" in line
    state = ref.seeded_state(ref.key_shapes("raft-stereo"))
    state["module.update_block.mask.2.weight"] = torch.zeros(576, 256, 1, 1)
    del state["module.context_zqr_convs.2.bias"]
    res = cli("teachers", "import", "raft-stereo", upstream_pth(tmp_path, "raft-stereo", state),
              "--out", tmp_path / "y.safetensors")
    line = res.stderr.strip()
    assert res.code == 1 and "\n" not in line
    assert "1 missing: context_zqr_convs.2.bias" in line
    assert "update_block.mask.2.weight [576, 256, 1, 1] (expected [144, 256, 1, 1])" in line
    with pytest.raises(ConfigError, match="RAFT-Stereo's download_models.sh") as e:
        get_teacher("raft-stereo-realtime")
    assert "\n" not in str(e.value)


def test_teachers_list_and_import_choices(cli, tmp_path, monkeypatch):
    from distill.cli._choices import ImportTeacher

    assert set(NAMES) <= {c.value for c in ImportTeacher}
    rows = {r["name"]: r for r in json.loads(cli("teachers", "list", "--json").stdout)}
    for name in NAMES:
        assert rows[name]["parameters"] == COUNTS[name] and rows[name]["status"] == "ok"
        assert rows[name]["components"] == ["d1", "d2", "flow"] and not rows[name]["weights_available"]
    res = cli("teachers", "import", "raft-stereo", upstream_pth(tmp_path, "raft-stereo"),
              "--out", tmp_path / "w" / "raft-stereo.safetensors")
    assert res.code == 0, res.stderr
    monkeypatch.setenv("DISTILL_RAFT_WEIGHTS", str(tmp_path / "w"))
    lines = cli("teachers", "list").stdout.splitlines()
    assert any(x.startswith("│ raft-stereo ") and "11,116,176" in x and "available" in x for x in lines)
    assert any(x.startswith("│ raft-stereo-realtime ") and "none: docs/teachers_raft.md" in x for x in lines)


def test_padding_sign_size_and_options(tmp_path):
    assert stereo_padding(375, 1242) == (3, 3, 4, 5) and stereo_padding(60, 130) == (15, 15, 2, 2)
    assert stereo_padding(64, 160) == (0, 0, 0, 0)
    assert min_width("raft-stereo") == 64 and min_width("raft-stereo-realtime") == 128
    weights = str(upstream_pth(tmp_path, "raft-stereo-realtime"))
    t = get_teacher("raft-stereo-realtime", weights=weights, iters="1")
    assert t.iters == 1 and get_teacher("raft-stereo-realtime", weights=weights).iters == 7
    assert get_teacher("raft-stereo", weights=str(upstream_pth(tmp_path, "raft-stereo"))).iters == 32
    narrow = np.zeros((1, 64, 96, 3), np.uint8)
    with pytest.raises(ConfigError, match="too narrow; it needs at least 97 px"):
        t.disparity(narrow, narrow)
    with pytest.raises(ConfigError, match="iters"):
        get_teacher("raft-stereo", weights=weights, iters="0")
    with pytest.raises(ConfigError, match="precision"):
        get_teacher("raft-stereo-realtime", weights=weights, precision="fp16")
    fp32 = t.disparity(ref.stereo_pair()[:1], ref.stereo_pair()[1:])
    t16 = get_teacher("raft-stereo-realtime", weights=weights, iters="1", precision="bf16")
    bf16 = t16.disparity(ref.stereo_pair()[:1], ref.stereo_pair()[1:])
    assert np.isfinite(bf16).all() and np.abs(bf16 - fp32).max() < 0.1 * np.abs(fp32).max() + 0.5
    assert t16.config_hash() != t.config_hash()
    # the sign: the teacher's disparity is minus the model's x-flow, on the unpadded grid
    pair = ref.stereo_pair()
    _, up = t.model(*(torch.nn.functional.pad(torch.from_numpy(a[None]).permute(0, 3, 1, 2).float(),
                                               [15, 15, 2, 2], mode="replicate") for a in pair), iters=1)
    np.testing.assert_array_equal(t.disparity(pair[:1], pair[1:])[0], -up[0, 0, 2:62, 15:145].detach().numpy())


def test_labels_have_the_stereo_teacher_contract(tmp_path):
    t = get_teacher("raft-stereo-realtime", weights=str(upstream_pth(tmp_path, "raft-stereo-realtime")), iters="1")
    pair = ref.stereo_pair()
    left, r = pair[:1], pair[1:]
    lab = t.predict(left, r, left, r)[0]
    lab.validate()
    assert lab.components() == ("d1", "d2", "flow") and lab.d1.shape == (60, 130)
    v, c = lab.valid["d1"], lab.confidence["d1"]
    assert (lab.d1[v] >= 0).all() and (c[~v] == 0).all() and (c[v] >= np.exp(-0.5)).all()
    assert (lab.d1[~v] == 0).all() and (lab.d2[~lab.valid["d2"]] == 0).all()
    # the right view comes from the mirrored pair: with it the left-right check keeps exactly its agreeing pixels
    d = t.disparity(left, r)[0]
    d_r = t.disparity(r[:, :, ::-1].copy(), left[:, :, ::-1].copy())[0][:, ::-1]
    from distill.teachers.opencv_stereo import lr_check

    want, _ = lr_check(np.maximum(d, 0), d >= 0, np.maximum(d_r, 0), d_r >= 0, 1.0)
    np.testing.assert_array_equal(v, want)
    other = get_teacher("raft-stereo-realtime", weights=str(tmp_path / "raft-stereo-realtime-upstream.pth"), iters="2")
    assert t.config_hash() != other.config_hash()


def test_generate_with_raft_stereo_on_a_synthetic_tree(tmp_path, cli):
    root = make_multiview(tmp_path / "kitti", seqs=1, frames=2, w=128, h=32)
    out = tmp_path / "labels"
    res = cli("generate", "--root", root, "--split", "multiview", "--teacher", "raft-stereo-realtime", "--out", out,
              "--workers", "0", "--device", "cpu", "--teacher-weights", upstream_pth(tmp_path, "raft-stereo-realtime"),
              "--teacher-option", "iters=1", "--json")
    assert res.code == 0, res.stderr
    summary = json.loads(res.stdout)
    assert summary["labelled"] == 1 and summary["failed"] == 0
    res = cli("generate", "--root", root, "--split", "multiview", "--teacher", "raft-stereo", "--out", tmp_path / "no",
              "--workers", "0", "--device", "cpu")
    assert res.code == 2 and "RAFT-Stereo's download_models.sh" in res.stderr
