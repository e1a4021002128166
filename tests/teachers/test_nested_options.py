"""Options of teachers inside composite teachers (``--teacher-option HEAD.KEY=VALUE``, distill.teachers.nested):
they reach the inner teacher, change the provenance, are refused in one line naming the dotted option, and carry an
inner RAFT's weights."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from distill.generate.plan import GenerateConfig
from distill.generate.run import provenance
from distill.labels.errors import ConfigError
from distill.labels.shard import sha256_file
from distill.labels.store import LabelStore
from distill.teachers.base import config_digest
from distill.teachers.registry import get_teacher
from tests.generate._tree import make_multiview
from tests.teachers import _raft_ref as ref
from tests.teachers.test_opencv import _batch, _sample


@pytest.fixture(autouse=True)
def _no_env_weights(one_thread, monkeypatch):
    monkeypatch.delenv("DISTILL_RAFT_WEIGHTS", raising=False)


@pytest.fixture
def stereo16(tmp_path) -> Path:
    """An OpenCVConfig TOML with SGBM limited to 16 disparities (192 by default)."""
    path = tmp_path / "stereo16.toml"
    path.write_text("[stereo]\nnum_disparities = 16\n")
    return path


@pytest.fixture
def farneback(tmp_path) -> Path:
    path = tmp_path / "farneback.toml"
    path.write_text('method = "farneback"\n')
    return path


def raft_pth(tmp_path: Path, seed: int = ref.SEED) -> Path:
    """RAFT's seeded state dict in princeton-vl's released file layout (a DataParallel state dict, torch.save)."""
    path = tmp_path / f"raft-{seed}.pth"
    torch.save(ref.seeded_state(ref.key_shapes("raft"), seed), path)
    return path


def prov(teacher: str, **opts):
    return provenance(GenerateConfig(root=Path("."), split="multiview", teacher=teacher, out=Path("l"),
                                     teacher_kwargs=opts))


def test_compose_component_option_reaches_its_teacher_and_its_output(stereo16):
    batch = _batch([_sample(0, d1=24, u=3, v=-2, d2=9)])
    t = get_teacher("compose", d1="opencv", d2="opencv", flow="opencv-flow", **{"d1.config": str(stereo16)})
    d1_teacher, d2_teacher = t.teachers[t.key["d1"]], t.teachers[t.key["d2"]]
    assert d1_teacher.config.stereo.num_disparities == 16 and d2_teacher.config.stereo.num_disparities == 192
    assert d1_teacher is not d2_teacher and len(t.teachers) == 3  # same name, other options: another instance
    got, default = t.predict(*batch)[0], get_teacher("opencv").predict(*batch)[0]
    assert abs(np.median(default.d1[default.valid["d1"]]) - 24) < 0.5  # 192 disparities find the true 24 px
    assert not (got.valid["d1"] & (got.d1 > 16)).any()  # 16 disparities cannot
    assert np.array_equal(got.d2, default.d2) and np.array_equal(got.valid["d2"], default.valid["d2"])


def test_flow_stereo_inner_options_reach_the_flow_teacher(stereo16, farneback):
    t = get_teacher("flow-stereo", flow="opencv", **{"flow.config": str(stereo16)})
    assert t.flow.config.stereo.num_disparities == 16
    batch = _batch([_sample(1, d1=5, u=3, v=-2, d2=6)])
    dis = get_teacher("flow-stereo").predict(*batch)[0]
    fb = get_teacher("flow-stereo", **{"flow.config": str(farneback)})
    assert fb.flow.config.method == "farneback"
    assert not np.array_equal(fb.predict(*batch)[0].flow, dis.flow)


def test_provenance_differs_by_inner_option_and_defaults_keep_their_hash(stereo16, farneback):
    base = prov("flow-stereo")
    assert prov("flow-stereo", flow="opencv-flow").config_hash == base.config_hash
    f = get_teacher("opencv-flow")
    formula = config_digest({"flow": ["opencv-flow", "1.0", f.config_hash()], "lr_max_diff": 1.0, "v_max": 1.0,
                             "d2_min_weight": 0.75})
    assert base.config_hash == formula  # the hash recorded before inner options existed
    other = prov("flow-stereo", **{"flow.config": str(farneback)})
    assert other.config_hash != base.config_hash and other.run_key != base.run_key
    c = [prov("compose", **opts) for opts in ({}, {"d1.config": str(stereo16)}, {"d2.config": str(stereo16)})]
    assert len({p.config_hash for p in c}) == 3 and len({p.run_key for p in c}) == 3


def test_nested_composites_take_doubly_dotted_options(farneback):
    t = get_teacher("compose", d1="flow-stereo", **{"d1.flow.config": str(farneback)})
    assert t.teachers[t.key["d1"]].flow.config.method == "farneback"
    assert t.teachers[t.key["flow"]].config.flow.method == "dis"  # the flow component's opencv: untouched
    with pytest.raises(ConfigError, match=r"^--teacher-option d1\.flow\.bogus: teacher opencv-flow takes no option"):
        get_teacher("compose", d1="flow-stereo", **{"d1.flow.bogus": "1"})


@pytest.mark.parametrize(("opts", "message"), [
    (["flow.itrs=2"], "--teacher-option flow.itrs: teacher opencv-flow takes no option 'itrs' (its options: "
                      "flow.config=<a TOML file of FlowConfig>)"),
    (["flow=raft", "flow.iters=abc"], "--teacher-option flow.iters=abc: teacher raft's iters is an integer"),
    (["flow=raft", "flow.precision=fp8"], None),  # refused by the constructor, after the weights: below
    (["lr_max_diff.x=1"], "--teacher-option lr_max_diff.x: teacher flow-stereo has no inner teacher 'lr_max_diff' "
                          "(its inner teachers: flow)"),
    (["flow=nosuch", "flow.iters=2"], "--teacher-option flow=nosuch: unknown teacher 'nosuch'"),
    (["flow=raft"], "--teacher-option flow=raft: raft: no weights; get the released checkpoints"),
    (["flow=raft"], "then pass --teacher-option flow.weights=FILE (after `distill teachers import`"),
])
def test_cli_refuses_bad_inner_options_in_one_line(cli, tmp_path, opts, message):
    if message is None:
        opts = [*opts, f"flow.weights={raft_pth(tmp_path)}"]
        message = "--teacher-option flow=raft: raft: precision must be fp32 or bf16 (got 'fp8')"
    root = make_multiview(tmp_path / "kitti", seqs=1, frames=2, w=96, h=48)
    res = cli("generate", "--root", root, "--split", "multiview", "--teacher", "flow-stereo", "--out",
              tmp_path / "labels", "--workers", "0", "--dry-run", *[a for o in opts for a in ("--teacher-option", o)])
    assert res.code == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and message in lines[0], res.stderr
    assert "Traceback" not in res.stderr


def test_compose_unknown_component_key_is_refused_in_one_line(cli, tmp_path):
    root = make_multiview(tmp_path / "kitti", seqs=1, frames=2, w=96, h=48)
    res = cli("generate", "--root", root, "--split", "multiview", "--teacher", "compose", "--out", tmp_path / "l",
              "--workers", "0", "--dry-run", "--teacher-option", "d1.num_disparities=128")
    assert res.code == 2
    assert res.stderr.strip().splitlines() == [
        "error: --teacher-option d1.num_disparities: teacher opencv takes no option 'num_disparities' (its options: "
        "d1.config=<a TOML file of OpenCVConfig>)"]


def test_inner_raft_weights_and_iters_by_option(tmp_path):
    a, b = raft_pth(tmp_path), raft_pth(tmp_path, ref.SEED + 1)
    t = get_teacher("flow-stereo", flow="raft", **{"flow.weights": str(a), "flow.iters": "2"})
    assert t.flow.weights_sha256 == sha256_file(a) and t.flow.iters == 2 and t.info().weights_loaded
    # the loaded weights are the file's: the inner model's tensors equal the seeded state's
    state = ref.seeded_state(ref.key_shapes("raft"))
    key = "module.fnet.conv1.weight"
    assert torch.equal(t.flow.model.state_dict()[key.removeprefix("module.")], state[key])
    c = get_teacher("compose", d1="flow-stereo", flow="raft", **{"d1.flow": "raft", "d1.flow.weights": str(a),
                                                                "flow.weights": str(b), "flow.iters": "1"})
    assert c.teachers[c.key["d1"]].flow.weights_sha256 == sha256_file(a)
    assert c.teachers[c.key["flow"]].weights_sha256 == sha256_file(b) and c.teachers[c.key["flow"]].iters == 1
    ha = prov("flow-stereo", flow="raft", **{"flow.weights": str(a)})
    hb = prov("flow-stereo", flow="raft", **{"flow.weights": str(b)})
    h2 = prov("flow-stereo", flow="raft", **{"flow.weights": str(a), "flow.iters": "2"})
    assert len({ha.config_hash, hb.config_hash, h2.config_hash}) == 3


def test_raft_stereo_takes_its_flow_raft_weights_by_option(tmp_path):
    stereo = tmp_path / "raft-stereo-realtime.pth"
    torch.save(ref.seeded_state(ref.key_shapes("raft-stereo-realtime")), stereo)
    flow = raft_pth(tmp_path)
    t = get_teacher("raft-stereo-realtime", weights=str(stereo), flow="raft",
                    **{"flow.weights": str(flow), "flow.iters": "3"})
    assert t.flow.name == "raft" and t.flow.iters == 3 and t.flow.weights_sha256 == sha256_file(flow)
    assert t.weights_sha256 == sha256_file(stereo)


def test_generate_flow_stereo_with_raft_weights_by_option(cli, tmp_path):
    root = make_multiview(tmp_path / "kitti", seqs=1, frames=2, w=128, h=121)
    out = tmp_path / "labels"
    weights = raft_pth(tmp_path)
    res = cli("generate", "--root", root, "--split", "multiview", "--teacher", "flow-stereo", "--out", out,
              "--workers", "0", "--device", "cpu", "--teacher-option", "flow=raft",
              "--teacher-option", f"flow.weights={weights}", "--teacher-option", "flow.iters=1")
    assert res.code == 0, res.stderr
    store = LabelStore(out)
    row = store.row(store.ids()[0])
    assert row["teacher_version"].startswith("1.0+raft@") and row["weights_sha256"] == sha256_file(weights)
    assert row["config_hash"] == prov("flow-stereo", flow="raft", **{"flow.weights": str(weights),
                                                                      "flow.iters": "1"}).config_hash


def test_a_recipe_sets_inner_options_by_quoted_dotted_keys_or_a_table(tmp_path, farneback):
    from distill.recipes import shipped
    from distill.reproduce.presets import get_preset

    smoke = shipped("table2")["smoke"].read_text(encoding="utf-8")
    head, _, _ = smoke.partition("[teacher_kwargs]")
    cases = [("compose", f'd1 = "flow-stereo"\n"d1.flow.config" = "{farneback}"\n',
              lambda t: t.teachers[t.key["d1"]].flow),
             ("flow-stereo", f'[teacher_kwargs.flow]\nconfig = "{farneback}"\n', lambda t: t.flow)]
    for teacher, body, inner in cases:
        recipe = tmp_path / "recipe.toml"
        text = head.replace('teacher = "distill.reproduce.teacher:RawOpenCVTeacher"', f'teacher = "{teacher}"')
        recipe.write_text(f"{text}[teacher_kwargs]\n{body}")
        preset = get_preset(str(recipe))
        assert inner(get_teacher(preset.teacher, **preset.teacher_kwargs)).config.method == "farneback", teacher


def test_an_inner_network_makes_generate_prefer_the_gpu():
    from distill.cli.generate import _teacher_runs_a_network

    assert not _teacher_runs_a_network("flow-stereo") and not _teacher_runs_a_network("compose", {"d1": "flow-stereo"})
    assert _teacher_runs_a_network("flow-stereo", {"flow": "raft"})
    assert _teacher_runs_a_network("compose", {"d1": "flow-stereo", "d1.flow": "raft-small"})
    assert not _teacher_runs_a_network("flow-stereo", {"flow": "nosuch"})  # refused later, with its message
