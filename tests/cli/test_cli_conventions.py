"""CLI conventions: fixed choices are enums that --help lists and typer validates, bracketed help text survives,
every option has help, ``--device auto``, sizes as W×H, and ``manifest`` reports with units."""

from __future__ import annotations

import pytest

from distill.cli import _choices as ch
from tests.conftest import KITTI_A, run_cli

DET = "tests.teachers._teacher:DetTeacher"


def _error_lines(stderr: str) -> list[str]:
    """stderr without click's usage preamble (``Usage: ...``, ``Try '... --help'``) and blank lines."""
    return [ln for ln in stderr.splitlines() if ln.strip() and not ln.startswith(("Usage: ", "Try '"))]


def test_train_help_keeps_brackets_and_lists_choices(cli):
    r = cli("train", "--help")
    assert r.code == 0, r.stderr
    out = " ".join(r.stdout.split())
    for text in ("[train]", "[loop]", "px-then-gt", "dense-3dcorr", "<gt|px|px+gt|px-then-gt|ft3d>",
                 "<full|dense-3dcorr|dense|baseline|tiny>", "<auto|cpu|cuda>", "[default: auto]"):
        assert text in out, text


@pytest.mark.parametrize(("args", "option", "value"), [
    (("train", "--schedule", "pxgt", "--out", "x"), "--schedule", "pxgt"),
    (("train", "--schedule", "gt", "--variant", "huge", "--out", "x"), "--variant", "huge"),
    (("predict", "--checkpoint", "c", "--root", "r", "--out", "o", "--precision", "fp8"), "--precision", "fp8"),
    (("predict", "--checkpoint", "c", "--root", "r", "--out", "o", "--device", "tpu"), "--device", "tpu"),
    (("generate", "--root", "r", "--out", "o", "--split", "multiveiw"), "--split", "multiveiw"),
    (("teachers", "import", "opencv", "ckpt", "--out", "o"), "NAME", "opencv"),
])
def test_bad_choice_is_one_line_exit_2(cli, args, option, value):
    r = cli(*args)
    assert r.code == 2, (r.code, r.stderr)
    assert "Traceback" not in r.stdout + r.stderr
    lines = _error_lines(r.stderr)
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr  # the library's refusals' style too
    assert option.lower() in lines[0].lower() and repr(value) in lines[0] and "is not one of" in lines[0]


def _commands():
    """(path, click command) of every leaf command of the app."""
    import typer

    from distill.cli import app

    def walk(cmd, path):
        subs = getattr(cmd, "commands", None)
        if subs:
            for name, sub in subs.items():
                yield from walk(sub, (*path, name))
        else:
            yield " ".join(path), cmd

    return list(walk(typer.main.get_command(app), ()))


def test_every_option_and_argument_has_help():
    missing = [f"{path}: {p.name}" for path, cmd in _commands() for p in cmd.params
               if p.name != "help" and not (getattr(p, "help", None) or "").strip()]
    assert missing == []
    assert len(_commands()) >= 14


def test_enums_match_the_library():
    from distill.kitti.model import SPLITS
    from distill.machine import PRECISIONS as TRAIN_PRECISIONS
    from distill.student.inference import PRECISIONS
    from distill.student.scale import SCALES
    from distill.student.variants import VARIANTS
    from distill.synth import PRESETS as SYNTH
    from distill.teachers.netdef.names import NETS
    from distill.training.stages import PRESETS, SCHEDULES

    def values(e):
        return {m.value for m in e}

    assert values(ch.Schedule) == set(SCHEDULES) and values(ch.TrainPreset) == set(PRESETS)
    assert values(ch.Variant) == set(VARIANTS) and values(ch.Split) == set(SPLITS)
    assert values(ch.Precision) == set(PRECISIONS) and values(ch.Scale) == set(SCALES)
    assert values(ch.SynthPreset) == set(SYNTH) and set(NETS) < values(ch.ImportTeacher)
    assert set(TRAIN_PRECISIONS) < values(ch.Precision)  # one enum: train takes all but fp16
    assert f"{ch.Schedule.PX_THEN_GT}" == str(ch.Schedule.PX_THEN_GT) == "px-then-gt"


def test_an_unknown_recipe_is_one_line_exit_2(cli):
    r = cli("reproduce", "table2", "--out", "o", "--preset", "huge")
    assert r.code == 2 and "Traceback" not in r.stderr
    assert _error_lines(r.stderr) == ["error: --preset: unknown recipe 'huge'; choose one of smoke, cpu, paper or "
                                      "give a recipe file (.toml)"]


def test_the_table_command_offers_the_shipped_recipes_and_at_most_four():
    """--preset's names come from the recipe files the package ships (no list kept by hand), and there are few."""
    from distill.recipes import preset_names, shipped

    names = preset_names()
    assert names[:3] == ["smoke", "cpu", "paper"] and len(names) <= 4
    assert set(names) == set(shipped("table2"))
    for cmd in ("table2", "gt-scarcity"):
        res = run_cli("reproduce", cmd, "--help")
        assert all(n in " ".join(res.stdout.split()) for n in names), cmd


def test_device_auto(monkeypatch):
    import torch

    from distill.cli.generate import _teacher_runs_a_network

    assert ch.resolve_device(ch.Device.AUTO) == ("cuda" if torch.cuda.is_available() else "cpu")
    assert ch.resolve_device(ch.Device.CPU) == "cpu" and ch.resolve_device(ch.Device.CUDA) == "cuda"
    monkeypatch.setattr(ch, "cuda_present", lambda: True)
    assert ch.resolve_device(ch.Device.AUTO) == "cuda"
    assert ch.resolve_device(ch.Device.AUTO, use_cuda=False) == "cpu"
    # generate: only a teacher with weights goes to the GPU (GT import and opencv would only cost dask workers)
    assert not _teacher_runs_a_network("gt") and not _teacher_runs_a_network("opencv")
    assert _teacher_runs_a_network("netdef-sceneflow") and _teacher_runs_a_network("pkg.mod:Teacher")


def test_device_defaults_to_auto_where_a_device_is_chosen(cli):
    for args in (("train",), ("predict",), ("generate",), ("reproduce", "table2")):
        out = " ".join(cli(*args, "--help").stdout.split())  # click wraps the help at the terminal's width
        assert "--device <auto|cpu|cuda>" in out and "[default: auto]" in out, args


@pytest.fixture(scope="module")
def label_sets(tmp_path_factory):
    """GT and teacher labels of the real KITTI samples (2 pairs at 1242×375)."""
    from tests.conftest import run_cli

    base = tmp_path_factory.mktemp("labels")
    for name, teacher in (("gt", "gt"), ("det", DET)):
        r = run_cli("generate", "--root", KITTI_A, "--split", "training", "--teacher", teacher,
                    "--out", base / name, "--workers", "0")
        assert r.code == 0, r.stderr
    return base


def test_manifest_stats_and_show_print_units(cli, label_sets):
    r = cli("manifest", "stats", label_sets / "det")
    assert r.code == 0, r.stderr
    lines = r.stdout.splitlines()
    assert "2 samples (2 ok, 0 failed)" in lines[0] and " MB (" in lines[0] and "MB/sample" in lines[0]
    assert " %" in r.stdout and " px" in r.stdout and "s/sample" in r.stdout
    assert "{" not in r.stdout and "0.93892" not in r.stdout  # no Python dicts, no raw floats
    r = cli("manifest", "show", label_sets / "det")
    assert r.code == 0 and "kitti15/training/000002_10" in r.stdout and " %" in r.stdout


def test_manifest_quality_says_why_it_cannot_score(cli, label_sets):
    r = cli("manifest", "quality", label_sets / "gt")
    assert r.code == 0, r.stderr
    assert r.stdout.strip().splitlines() == [
        "nothing to score: the label set holds GT only (source gt); quality scores teacher labels against GT"]
    r = cli("manifest", "quality", label_sets / "det", "--source", "nobody")
    assert r.stdout.strip() == "nothing to score: no labelled samples match the filters"
    r = cli("manifest", "quality", label_sets / "gt", "--json")
    import json

    assert json.loads(r.stdout)["reason"].startswith("the label set holds GT only")
    r = cli("manifest", "quality", label_sets / "det")
    assert r.code == 0 and "disp_occ_0" in r.stdout and "samples scored: 2 of det" in r.stdout


def test_one_precision_enum_and_training_refuses_fp16(cli, tmp_path):
    r = cli("train", "--schedule", "gt", "--out", tmp_path / "run", "--precision", "fp16")
    assert r.code == 2 and _error_lines(r.stderr) == [
        "error: --precision fp16: training runs in auto, fp32 or bf16 (fp16 would need loss scaling)"]
    assert not (tmp_path / "run").exists()
    from distill.student.inference import inference_precision

    assert inference_precision("bf16") == "bf16" and inference_precision("auto", "cuda:0") == "fp32"
    assert inference_precision("auto", "cpu", ["avx2", "fma"]) == "fp32"
    assert inference_precision("auto", "cpu", ["avx512f", "avx512_bf16"]) == "bf16"
