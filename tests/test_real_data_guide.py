"""docs/real_data.md: every `distill` command in its code blocks is one the CLI accepts, and its facts hold.

The commands cannot run here (no KITTI, no GPU), so each one is parsed against the real click command without
invoking it: an option the command lacks, a value outside an option's choices or a missing required option
fails the test, placeholders such as KITTI/ or RUNS/ do not (no option checks that a path exists at parse time).
"""

from __future__ import annotations

import json
import re
import shlex
import sys
from pathlib import Path

import pytest
import typer
from typer.main import get_command

from tests.conftest import run_cli

GUIDE = Path(__file__).resolve().parents[1] / "docs" / "real_data.md"
# click's exceptions, or the copy of click that typer vendors (typer >= 0.2x): whichever the CLI raises
_errors = sys.modules[typer.BadParameter.__module__]
UsageError, NoSuchOption, MissingParameter = _errors.UsageError, _errors.NoSuchOption, _errors.MissingParameter


def guide_commands(text: str) -> list[list[str]]:
    """The arguments after ``distill`` of every command line in the guide's fenced code blocks, as a shell splits
    them (backslash continuations joined, ``#`` comments dropped)."""
    out = []
    for block in re.findall(r"```[^\n]*\n(.*?)```", text, flags=re.S):
        for line in block.replace("\\\n", " ").splitlines():
            words = shlex.split(line, comments=True)
            if words and words[0] == "distill":
                out.append(words[1:])
    return out


def parse(args: list[str]):
    """Resolve ``distill ARGS`` to its (sub)command and parse the arguments against it, running nothing.

    Returns the command's click context. Raises UsageError (unknown command or option, a value outside the
    choices, a missing required option), the errors on which the CLI exits 2.
    """
    from distill.cli import app

    cmd, ctx, name, rest = get_command(app), None, "distill", list(args)
    while hasattr(cmd, "resolve_command"):  # a group: its name, then the subcommand's arguments
        ctx = cmd.make_context(name, list(rest), parent=ctx)
        name, cmd, rest = cmd.resolve_command(ctx, rest)
    return cmd.make_context(name, rest, parent=ctx)


def _path(ctx) -> str:
    """``teachers import``, ``train``, …: the command's name under distill."""
    return ctx.command_path.removeprefix("distill ")


def _value(ctx, name: str):
    """A parsed option's value (an enum option's plain string)."""
    v = ctx.params[name]
    return getattr(v, "value", v)


COMMANDS = guide_commands(GUIDE.read_text())


@pytest.mark.parametrize("args", COMMANDS, ids=[" ".join(a[:3]) for a in COMMANDS])
def test_cli_accepts_every_guide_command(args):
    parse(args)


def test_the_parse_check_has_teeth():
    """What the CLI would refuse, the check refuses too."""
    ok = ["train", "--schedule", "gt", "--out", "RUNS/x"]
    assert _value(parse(ok), "schedule") == "gt" and _path(parse(ok)) == "train"
    with pytest.raises(NoSuchOption):
        parse([*ok, "--no-such-option"])
    with pytest.raises(typer.BadParameter):
        parse(["train", "--schedule", "nope", "--out", "RUNS/x"])
    with pytest.raises(MissingParameter):
        parse(["predict", "--root", "KITTI", "--out", "PRED"])  # no --checkpoint
    with pytest.raises(UsageError):
        parse(["teachers", "export"])


def test_guide_covers_the_whole_path():
    """Every step the guide promises has its command: discovery, the three imports, labels, FT3D pre-training,
    the four Table 2 schedules, predict, eval and reproduce, the GPU steps with --device cuda."""
    parsed = [(parse(a), a) for a in COMMANDS]
    paths = {_path(c) for c, _ in parsed}
    assert {"splits", "teachers import", "generate", "train", "predict", "eval", "reproduce table2"} <= paths
    imports = {_value(c, "name") for c, _ in parsed if _path(c) == "teachers import"}
    assert imports == {"netdef-dispnet-css", "netdef-flownet-css", "netdef-occ-fill"}
    schedules = {_value(c, "schedule") for c, _ in parsed if _path(c) == "train"}
    assert schedules == {"gt", "px", "px+gt", "px-then-gt", "ft3d"}
    for c, args in parsed:
        if _path(c) in ("train", "predict", "reproduce table2") or "netdef-sceneflow" in args:
            assert _value(c, "device") == "cuda", " ".join(args)


def test_imported_weights_have_the_names_the_ensemble_reads():
    """``--teacher-weights WEIGHTS`` works only if the imports wrote the fixed file names of a weights DIR."""
    from distill.teachers.netdef.names import NETS

    for ctx in (parse(a) for a in COMMANDS):
        if _path(ctx) == "teachers import":
            assert ctx.params["out"] == f"WEIGHTS/{NETS[_value(ctx, 'name')][2]}"


def test_guide_names_the_official_downloads():
    text = GUIDE.read_text()
    for where in ("http://www.cvlibs.net/datasets/kitti/eval_scene_flow.php", "data_scene_flow.zip",
                  "data_scene_flow_calib.zip", "data_scene_flow_multiview.zip",
                  "https://github.com/lmb-freiburg/netdef_models", "download_snapshots.sh",
                  "https://lmb.informatik.uni-freiburg.de/resources/datasets/SceneFlowDatasets.en.html"):
        assert where in text, where


def test_the_unzipped_layout_is_what_discovery_reads(tmp_path):
    """The guide's three `unzip -d` targets, in miniature (24×8 PNGs, 2 sequences), give all four splits."""
    from tests.kitti.kitti_trees import CALIB, multiview_split, scene_flow_split

    root = tmp_path / "KITTI"
    seqs = (0, 1)
    scene_flow_split(root / "data_scene_flow" / "training", seqs)
    scene_flow_split(root / "data_scene_flow" / "testing", seqs, gt=())
    for part in ("training", "testing"):
        multiview_split(root / "data_scene_flow_multiview" / part, seqs)
        calib = root / "data_scene_flow_calib" / part / "calib_cam_to_cam"
        calib.mkdir(parents=True)
        for s in seqs:
            (calib / f"{s:06d}.txt").write_text(CALIB)
    r = run_cli("splits", "--root", root, "--json")
    assert r.code == 0, r.stdout[-2000:] + r.stderr
    found = json.loads(r.stdout)
    assert found["layout"] == "kitti-zips"
    counts = {name: (s["usable"], s["with_calib"]) for name, s in found["splits"].items()}
    assert counts == {"training": (2, 2), "testing": (2, 2), "multiview": (40, 40), "multiview-testing": (40, 40)}
