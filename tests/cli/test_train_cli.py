"""`distill train` end to end on a synthetic tree: GT + OpenCV proxy labels → px-then-gt smoke run → exports.

One tree (5 sequences, 256×128; proxies of 2 sequences) and one finished run are shared by the checks;
each helper checks one promise of the command (dry-run, overlap refusal, exports, resume, --init).
"""

from __future__ import annotations

import json

import pytest
import torch

from tests.conftest import run_cli

TINY = ["--preset", "smoke", "--variant", "tiny", "--workers", "0", "--seed", "1"]


@pytest.fixture
def tree(tmp_path_factory, one_thread):
    from distill.synth import SynthConfig, generate_tree

    base = tmp_path_factory.mktemp("train_cli")
    # frames=12 (the minimum: pairs 00→01 … 10→11) keeps the OpenCV labelling to 22 samples (~7 s under load)
    root = generate_tree(base / "kitti", SynthConfig(sequences=5, width=256, height=128, seed=3, frames=12))
    gt, px = base / "gt", base / "px"
    r = run_cli("generate", "--root", root, "--split", "training", "--teacher", "gt", "--out", gt, "--workers", "0")
    assert r.code == 0, r.stderr
    r = run_cli("generate", "--root", root, "--split", "multiview", "--teacher", "opencv", "--out", px,
                "--sequences", "0-1", "--workers", "0")
    assert r.code == 0, r.stderr
    # log_every 1: a TensorBoard image panel at the last step of each stage too
    (base / "cfg.toml").write_text("[loop]\nlog_every = 1\n")
    return {"root": root, "gt": gt, "px": px, "cfg": base / "cfg.toml", "base": base}


def _args(tree, out, *extra, schedule="px-then-gt"):
    return ["train", "--schedule", schedule, "--root", tree["root"], "--labels", tree["px"], "--gt-labels",
            tree["gt"], "--out", out, "--config", tree["cfg"], *TINY, *extra]


def _train(tree):
    out = tree["base"] / "run"
    r = run_cli(*_args(tree, out))
    assert r.code == 0, r.stderr[-3000:]
    return out, r


def test_train_cli_end_to_end(tree, monkeypatch):
    """One test, so that pytest -n 2 builds the tree once (a module fixture is built per xdist worker)."""
    _dry_run(tree)
    _print_config_round_trips(tree)
    _overlap_refused(tree)
    _masks_missing_refused(tree)
    drawn = _record_curves_png(monkeypatch)
    finished = _train(tree)
    _exports_and_validation(finished)
    _curves_png_after_each_validation(finished, drawn)
    _resume_is_a_no_op(tree, finished)
    _config_reproduces_the_run(tree, finished)
    _init_from_an_export(tree, finished)
    _safetensors_export_is_accepted(tree, finished)
    _resume_conflict_names_the_keys(tree, finished)


def _record_curves_png(monkeypatch) -> list[tuple[int, str]]:
    """Each redraw of RUN/curves.png: (validations in val.jsonl then, the PNG's description after it)."""
    from PIL import Image

    import distill.training.run as run_mod
    from distill.training.curves import CURVE, read_curve

    drawn, real = [], run_mod.refresh_curves_png

    def refresh(run, *a):
        assert real(run, *a)
        with Image.open(run / "curves.png") as im:
            drawn.append((len(read_curve(run / CURVE)), im.text["Description"]))
        return True

    monkeypatch.setattr(run_mod, "refresh_curves_png", refresh)
    return drawn


def _curves_png_after_each_validation(finished, drawn):
    """RUN/curves.png is redrawn after every validation (step 0, each stage's validations and ends: 4 + 2 steps)."""
    from distill.training.curves import CURVE, read_curve

    out, _ = finished
    records = read_curve(out / CURVE)
    steps = [r["global_step"] for r in records]
    assert len(records) >= 3 and steps[0] == 0 and steps[-1] == 6
    assert [n for n, _ in drawn] == list(range(1, len(records) + 1))
    assert [d for _, d in drawn] == [f"validations {i + 1}, last global step {g}" for i, g in enumerate(steps)]
    assert (out / "curves.png").is_file() and not list(out.glob(".curves.tmp-*"))


def _print_config_round_trips(tree):
    """--print-config prints the resolved config; --config of that file prints it again byte for byte; --set
    overrides one key; nothing is written."""
    out = tree["base"] / "printed_run"
    r = run_cli(*_args(tree, out, "--print-config"))
    assert r.code == 0, r.stderr
    text = r.stdout
    assert '[run]\nschedule = "px-then-gt"\npreset = "smoke"\nvariant = "tiny"\nseed = 1\n' in text
    assert "[loop]" in text and "log_every = 1" in text and not out.exists()
    printed = tree["base"] / "printed.toml"
    printed.write_text(text)
    again = run_cli("train", "--config", printed, "--out", out, "--workers", "0", "--print-config")
    assert again.code == 0 and again.stdout == text, again.stderr
    changed = run_cli("train", "--config", printed, "--out", out, "--workers", "0", "--print-config",
                      "--set", "train.lr0=2e-4", "--set", "train.crop=[128, 64]", "--set", "run.seed=3")
    assert changed.code == 0, changed.stderr
    assert "lr0 = 0.0002" in changed.stdout and "seed = 3" in changed.stdout and "crop = [\n    128,\n    64,\n]" \
        in changed.stdout
    # no --preset and no --config: the shipped quick recipe (tiny, 240 + 60 steps), not the paper's 50k
    quick = run_cli("train", "--schedule", "px-then-gt", "--root", tree["root"], "--labels", tree["px"],
                    "--gt-labels", tree["gt"], "--out", out, "--workers", "0", "--print-config")
    assert quick.code == 0, quick.stderr
    assert 'preset = "ablation"\nvariant = "tiny"' in quick.stdout and "steps = 240\ngt_steps = 60" in quick.stdout
    for bad, says in (("train.lr0=nan", "--set: [train] lr0"), ("lr0=1", "--set lr0=1: expected SECTION.KEY=VALUE"),
                      ("model.width=3", "--set model.width=3: unknown section 'model'"),
                      ("train.steps=-1", "[train] steps")):
        r = run_cli("train", "--config", printed, "--out", out, "--print-config", "--set", bad)
        assert r.code == 2 and "Traceback" not in r.stderr and says in r.stderr, (bad, r.stderr)
        assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def _exports_and_validation(finished):
    from distill.student.checkpoint import load_checkpoint

    out, r = finished
    summary = json.loads(r.stdout.strip().splitlines()[-1])
    assert summary["finished"] and summary["stage"] == 2
    assert "validation on the last fifth of this tree's sequences: 4 (1 of 5)" in r.stderr
    assert "validation (1 pairs) stage 0 step 4" in r.stderr and "validation (1 pairs) stage 1 step 2" in r.stderr
    assert {"D1-all", "D2-all", "Fl-all", "SF-all"} <= set(summary["val"])
    assert all(0.0 <= v <= 100.0 for v in summary["val"].values())
    ex0, ex1 = out / "stage0_px.pt", out / "stage1_gt.pt"
    m0, meta0 = load_checkpoint(ex0, variant="tiny")
    m1, meta1 = load_checkpoint(ex1, variant="tiny")
    assert meta0["provenance"]["stage"] == "px" and meta1["provenance"]["steps"] == 2
    # each export records the frames it trained at (the tree's 256×128, beside the stage's crop)
    for m, meta in ((m0, meta0), (m1, meta1)):
        assert meta["provenance"]["scale"]["width"] == 256 and meta["provenance"]["scale"]["height"] == 128
        assert (m.trained_scale.width, m.trained_scale.height, m.trained_scale.source) == (256, 128, "frames")
    from distill.training.loop import read_state

    state = read_state(out / "state.pt")  # one checkpoint format: the resume state carries the run's config
    assert state["trainer_state"]["stage"] == 2 and state["trainer_state"]["done"] == ["px", "gt"]
    assert state["provenance"]["config"]["run"]["schedule"] == "px-then-gt" and state["config"] == m1.config.to_dict()
    assert meta1["provenance"]["config"] == state["provenance"]["config"]
    # the GT stage trained on from the px stage's weights: the final export is the final state, and differs
    s1 = m1.state_dict()
    assert all(torch.equal(s1[k], v) for k, v in state["model"].items())
    st, _ = load_checkpoint(out / "stage1_gt.safetensors", variant="tiny")  # the export for other tools
    assert all(torch.equal(s1[k], v) for k, v in st.state_dict().items())
    assert any(not torch.equal(s1[k], v) for k, v in m0.state_dict().items())
    from distill.training.config_file import read_config

    cfg = read_config(out / "config.toml")
    assert cfg["val_sequences"] == (4,) and cfg["train_sequences"] == (0, 1, 2, 3)
    assert cfg["schedule"] == "px-then-gt" and cfg["seed"] == 1 and cfg["loop"]["log_every"] == 1
    # TensorBoard: scalars and the image panels (flow/d1, gt and pred)
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    acc = EventAccumulator(str(out / "tb"), size_guidance={"images": 0, "scalars": 0})
    acc.Reload()
    tags = acc.Tags()
    assert {"train/loss", "val/D1-all", "val/Fl-all"} <= set(tags["scalars"])
    assert {"flow/gt", "flow/pred", "d1/gt", "d1/pred"} <= set(tags["images"])


def _dry_run(tree):
    out = tree["base"] / "dry"
    r = run_cli(*_args(tree, out, "--dry-run"))
    assert r.code == 0, r.stderr
    assert "stage 0 px: 22 samples (0 GT) of proxy/multiview, 4 steps, batch 2, crop 256x64" in r.stdout
    assert "stage 1 gt: 4 samples (4 GT) of gt/training, 2 steps" in r.stdout
    assert "lr 3e-05 from step 0" in r.stdout and "train sequences 0-3" in r.stdout
    assert not out.exists()
    js = json.loads(run_cli(*_args(tree, out, "--dry-run", "--json")).stdout)
    assert [s["samples"] for s in js["stages"]] == [22, 4] and js["stages"][1]["lr"][0] == [0, 1.5e-05]
    assert js["val_sequences"] == "4" and not out.exists()
    from distill.machine import train_precision

    auto = train_precision("auto", "cpu")
    assert js["precision"] == auto[0] and f"precision {auto[0]} ({auto[1]})" in r.stdout
    # --precision wins over the config's [loop] precision, as every option given
    cfg = tree["base"] / "bf16.toml"
    cfg.write_text("[loop]\nprecision = \"fp32\"\n")
    args = [a if a != tree["cfg"] else cfg for a in _args(tree, out, "--dry-run", "--json", "--precision", "bf16")]
    assert json.loads(run_cli(*args).stdout)["precision"] == "bf16"


def _overlap_refused(tree):
    out = tree["base"] / "overlap"
    r = run_cli(*_args(tree, out, "--train-sequences", "0-4"))
    assert r.code == 2
    assert "overlap the validation sequences: 4" in r.stderr
    assert not out.exists()


def _masks_missing_refused(tree):
    """proxy_valid_with on labels without the masks it names: one line before any step, not a traceback."""
    cfg = tree["base"] / "masked.toml"
    cfg.write_text('[train]\nproxy_valid_with = "consistent"\n')
    out = tree["base"] / "masked"
    r = run_cli("train", "--schedule", "px", "--root", tree["root"], "--labels", tree["px"], "--out", out,
                "--config", cfg, *TINY)
    assert r.code == 2, r.stderr[-3000:]
    assert f"--labels {tree['px']}: the labels carry no 'consistent_<component>' extras" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1
    assert not out.exists()


def _resume_is_a_no_op(tree, finished):
    out, _ = finished
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    r = run_cli(*_args(tree, out, "--resume"))
    assert r.code == 0, r.stderr
    assert json.loads(r.stdout.strip().splitlines()[-1])["finished"]
    assert "already finished" in " ".join(r.stderr.split())  # rich wraps long lines
    after = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    assert after == before  # nothing rewritten, no new TensorBoard file
    # a second run into the same folder without --resume is refused
    assert run_cli(*_args(tree, out)).code == 2


def _config_reproduces_the_run(tree, finished):
    """`distill train --config RUN/config.toml` alone trains the same run again: bit-identical final weights."""
    from distill.student.checkpoint import read_checkpoint

    out, _ = finished
    again = tree["base"] / "again"
    r = run_cli("train", "--config", out / "config.toml", "--out", again, "--workers", "0")
    assert r.code == 0, r.stderr[-3000:]
    assert (again / "config.toml").read_text() == (out / "config.toml").read_text()
    a, b = read_checkpoint(out / "stage1_gt.pt")["model"], read_checkpoint(again / "stage1_gt.pt")["model"]
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def _init_from_an_export(tree, finished):
    from distill.student.checkpoint import load_checkpoint

    out, _ = finished
    ex = out / "stage1_gt.pt"
    cfg = tree["base"] / "one.toml"
    cfg.write_text("[train]\nsteps = 1\n")
    run = tree["base"] / "init"
    r = run_cli("train", "--schedule", "gt", "--root", tree["root"], "--gt-labels", tree["gt"], "--out", run,
                "--config", cfg, "--init", ex, *TINY)
    assert r.code == 0, r.stderr[-3000:]
    start, _ = load_checkpoint(ex, variant="tiny")
    end, _ = load_checkpoint(run / "stage0_gt.pt", variant="tiny")
    # one Adam step at lr 3e-5 from the init weights: close to them, but moved
    diffs = [float((a - b).abs().max()) for a, b in zip(start.state_dict().values(), end.state_dict().values(),
                                                          strict=True) if a.is_floating_point()]
    assert 0 < max(diffs) < 1e-3
    bad = run_cli("train", "--schedule", "gt", "--root", tree["root"], "--gt-labels", tree["gt"], "--out",
                  tree["base"] / "wrong", "--config", cfg, "--init", ex, "--preset", "smoke", "--variant", "baseline",
                  "--workers", "0")
    assert bad.code == 2 and str(ex) in bad.stderr


def _safetensors_export_is_accepted(tree, finished):
    """The .safetensors + .json export train writes is what predict --checkpoint and train --init take too."""
    from distill.student.checkpoint import load_checkpoint

    out, _ = finished
    ex = out / "stage1_gt.safetensors"
    pred = tree["base"] / "pred_st"
    r = run_cli("predict", "--checkpoint", ex, "--root", tree["root"], "--split", "training", "--sequences", "0",
                "--out", pred)
    assert r.code == 0, r.stderr[-3000:]
    assert sorted(p.name for p in (pred / "flow").iterdir()) == ["000000_10.png"]
    cfg = tree["base"] / "one.toml"
    run = tree["base"] / "init_st"
    r = run_cli("train", "--schedule", "gt", "--root", tree["root"], "--gt-labels", tree["gt"], "--out", run,
                "--config", cfg, "--init", ex, *TINY)
    assert r.code == 0, r.stderr[-3000:]
    start, _ = load_checkpoint(out / "stage1_gt.pt", variant="tiny")
    end, _ = load_checkpoint(run / "stage0_gt.pt", variant="tiny")
    diffs = [float((a - b).abs().max()) for a, b in zip(start.state_dict().values(), end.state_dict().values(),
                                                          strict=True) if a.is_floating_point()]
    assert 0 < max(diffs) < 1e-3  # one step from the export's weights, as from the .pt


def _resume_conflict_names_the_keys(tree, finished):
    """--resume with another configuration: refused naming each differing key with both values."""
    out, _ = finished
    r = run_cli(*_args(tree, out, "--resume", "--seed", "2", "--set", "train.lr0=2e-4"))
    assert r.code == 2, r.stderr
    line = " ".join(r.stderr.split())
    assert "refusing to resume" in line and "[run] seed: started with 1, now 2" in line, line
    assert "[train] lr0: started with unset, now 0.0002" in line or "[train] lr0: started with" in line, line
    assert "[run] schedule" not in line  # only what differs


def test_config_differences_names_each_key_with_both_values():
    from distill.training.run import config_differences

    a = {"run": {"seed": 1, "root": "/a", "train_sequences": [0, 1]}, "train": {"lr0": 1e-4}}
    b = {"run": {"seed": 1, "root": "/b", "train_sequences": [0]}, "train": {"lr0": 1e-4, "crop": [64, 64]}}
    assert config_differences(a, b) == ["[run] root: started with '/a', now '/b'",
                                        "[run] train_sequences: started with [0, 1], now [0]",
                                        "[train] crop: started with unset, now [64, 64]"]
    assert config_differences(a, a) == []


def test_config_reads_validations_per_stage_and_refuses_a_negative_count(tmp_path):
    from distill.labels.errors import ConfigError
    from distill.training.config_file import read_config

    f = tmp_path / "c.toml"
    f.write_text("[loop]\nval_every = 15\nstage_val_points = 20\n")
    assert read_config(f)["loop"] == {"val_every": 15, "stage_val_points": 20}
    f.write_text("[loop]\nstage_val_points = -1\n")
    with pytest.raises(ConfigError, match="stage_val_points"):
        read_config(f)
    f.write_text("[loop]\nprecision = \"fp16\"\n")
    with pytest.raises(ConfigError, match=r"c.toml: \[loop\] precision must be one of auto, fp32, bf16, got 'fp16'"):
        read_config(f)
