"""Checkpoints: exact round trip of weights / config / provenance / optimizer / trainer state; refusals."""

from __future__ import annotations

import pytest
import torch

from distill.labels.errors import ConfigError, DataError
from distill.student import build_student
from distill.student.checkpoint import load_checkpoint, read_checkpoint, save_checkpoint

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def trained():
    torch.manual_seed(0)
    m = build_student("tiny", corr_impl="naive")
    opt = torch.optim.Adam(m.parameters(), lr=1e-3)
    for p in m.parameters():  # a real Adam step (state exp_avg / exp_avg_sq / step) without a forward pass
        p.grad = torch.randn_like(p)
    opt.step()
    return m, opt


def test_round_trip_exact(tmp_path, trained):
    m, opt = trained
    rng = torch.get_rng_state()
    state = {"step": 7, "stage": "px", "lr": 3e-5, "rng": {"torch": rng, "python": (3, (1, 2, 3), None)},
             "history": [1.5, 2.5], "flags": {"done": True}, 3: "int key"}
    prov = {"labels": "/data/labels", "schedule": "px-then-gt", "stage": "gt", "step": 123}
    p = save_checkpoint(tmp_path / "a" / "ckpt.pt", m, provenance=prov, optimizer=opt, trainer_state=state)
    model, meta = load_checkpoint(p, variant="tiny")
    assert meta["variant"] == "tiny" and meta["provenance"] == prov
    assert meta["config"] == m.config.to_dict() and model.config == m.config
    for k, v in m.state_dict().items():
        assert torch.equal(model.state_dict()[k], v), k
    ts = meta["trainer_state"]
    assert torch.equal(ts["rng"]["torch"], rng) and ts["rng"]["python"] == (3, (1, 2, 3), None)
    assert {k: v for k, v in ts.items() if k != "rng"} == {k: v for k, v in state.items() if k != "rng"}
    opt2 = torch.optim.Adam(model.parameters(), lr=1.0)
    opt2.load_state_dict(meta["optimizer"])
    s1, s2 = opt.state_dict(), opt2.state_dict()
    assert s1["param_groups"] == s2["param_groups"]
    for i in s1["state"]:
        for key in s1["state"][i]:
            assert torch.equal(s1["state"][i][key], s2["state"][i][key])
    assert not list(tmp_path.glob("a/.*tmp*"))  # no temporary left behind


def test_wrong_variant_refused(tmp_path, trained):
    m, _ = trained
    p = save_checkpoint(tmp_path / "t.pt", m, provenance={})
    with pytest.raises(ConfigError) as e:
        load_checkpoint(p, variant="full")
    assert str(p) in str(e.value) and "'tiny'" in str(e.value) and "'full'" in str(e.value)


def test_weights_that_do_not_fit_refused(tmp_path, trained):
    m, _ = trained
    p = save_checkpoint(tmp_path / "t.pt", m, provenance={})
    blob = read_checkpoint(p)
    blob["config"]["radius"] = 2  # a config the weights do not fit
    torch.save(blob, p)
    with pytest.raises(ConfigError, match="do not fit"):
        load_checkpoint(p)


def test_bad_files(tmp_path):
    with pytest.raises(DataError, match="missing"):
        load_checkpoint(tmp_path / "nope.pt")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(DataError, match="not a readable checkpoint"):
        load_checkpoint(junk)
    other = tmp_path / "other.pt"
    torch.save({"weights": torch.zeros(2)}, other)
    with pytest.raises(DataError, match="not a distill DWARF checkpoint"):
        load_checkpoint(other)


def test_unstorable_state_refused_at_save(tmp_path, trained):
    import numpy as np

    m, _ = trained
    with pytest.raises(ConfigError, match="ndarray"):
        save_checkpoint(tmp_path / "x.pt", m, provenance={}, trainer_state={"np": np.zeros(3)})
    assert not (tmp_path / "x.pt").exists()


def test_safetensors_export_round_trip(tmp_path, trained):
    from safetensors.torch import load_file

    from distill.student.checkpoint import save_safetensors

    m, _ = trained
    p = save_safetensors(tmp_path / "w.safetensors", m, provenance={"stage": "gt"})
    assert set(load_file(str(p))) == set(m.state_dict())  # a plain safetensors file for other tools
    model, meta = load_checkpoint(p, variant="tiny")
    assert meta["provenance"] == {"stage": "gt"} and model.config == m.config  # JSON keeps tuples as lists
    assert meta["optimizer"] is None and meta["trainer_state"] is None
    assert all(torch.equal(model.state_dict()[k], v) for k, v in m.state_dict().items())
    p.with_suffix(".json").unlink()
    with pytest.raises(DataError, match="w.json"):
        load_checkpoint(p)


def test_safetensors_export_is_byte_identical_across_saves(tmp_path, trained):
    """Identical weights give identical files (safetensors orders a metadata map at random: one key only)."""
    import hashlib

    from distill.student.checkpoint import save_safetensors

    m, _ = trained
    digests = {hashlib.sha256(save_safetensors(tmp_path / f"w{i}.safetensors", m, provenance={"a": 1, "b": 2})
                              .read_bytes()).hexdigest() for i in range(8)}
    assert len(digests) == 1
    jsons = {(tmp_path / f"w{i}.json").read_text() for i in range(8)}
    assert len(jsons) == 1


def test_resume_state_is_a_checkpoint_and_old_states_are_named(tmp_path, trained):
    from distill.training.loop import read_state, save_state

    m, opt = trained
    save_state(tmp_path / "state.pt", m, opt, 1, 5, {"config": {"run": {"seed": 3}}}, ("px",))
    blob = read_state(tmp_path / "state.pt")
    assert blob["trainer_state"]["stage"] == 1 and blob["trainer_state"]["step"] == 5
    assert blob["trainer_state"]["done"] == ["px"] and blob["provenance"]["config"]["run"]["seed"] == 3
    assert torch.equal(blob["trainer_state"]["torch_rng"], torch.get_rng_state())
    assert blob["optimizer"]["state"] and blob["variant"] == "tiny"
    old = tmp_path / "old_state.pt"  # the untagged resume state of earlier versions
    torch.save({"model": m.state_dict(), "stage": 1, "step": 5, "optimizer": None}, old)
    with pytest.raises(DataError, match="old_state.pt.*older distill"):
        read_state(old)
    export = save_checkpoint(tmp_path / "export.pt", m, provenance={})
    with pytest.raises(DataError, match="export.pt.*not a resume state"):
        read_state(export)
