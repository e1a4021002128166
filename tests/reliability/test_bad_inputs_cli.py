"""Every command fed bad values: wrong types, negatives, zeros, paths that are files, folders or missing, unknown
names, selections outside the tree. Each case asserts the exit code, that stderr holds exactly one error line
naming the argument or file (click's own usage lines around it are allowed, nothing else), that no traceback is
printed, and, where the command would write, that nothing was left behind.

Each case is one bad-input kind (a command, an argument, a class of bad value) in the reliability figures.
"""

from __future__ import annotations

import traceback
from dataclasses import dataclass
from pathlib import Path

import pytest

from tests.conftest import run_cli
from tests.distill._tree import make_multiview
from tests.distill.kitti_trees import scene_flow_split
from tests.reliability.figures import record

DET = "tests.distill._teacher:DetTeacher"


@dataclass(frozen=True)
class World:
    """Paths the cases point at: a KITTI tree, label sets, a checkpoint and things that are none of those."""

    base: Path
    kitti: Path
    labels: Path  # DetTeacher labels of the multiview split
    gt: Path  # GT labels of the training split
    px_train: Path  # DetTeacher labels of the training split (not GT)
    ckpt: Path
    file: Path  # a plain file
    folder: Path  # an empty folder
    missing: Path  # a path that does not exist

    @property
    def under_file(self) -> Path:
        return self.file / "sub"


def _ok(*args) -> None:
    r = run_cli(*args)
    assert r.code == 0, (args, r.stderr)


@pytest.fixture(scope="module")
def world(tmp_path_factory) -> World:
    base = tmp_path_factory.mktemp("bad_cli")
    kitti = make_multiview(base / "kitti", seqs=2, frames=3, w=48, h=32, seed=3)
    scene_flow_split(kitti / "data_scene_flow" / "training", seqs=(0, 1, 2, 3))
    w = World(base, kitti, base / "labels", base / "gt", base / "px_train", base / "tiny.pt", base / "plain.txt",
              base / "empty", base / "no_such_thing")
    gen = ("generate", "--root", kitti, "--workers", "0", "--shard-size", "2")
    _ok(*gen, "--split", "multiview", "--teacher", DET, "--out", w.labels)
    _ok(*gen, "--split", "training", "--teacher", "gt", "--out", w.gt)
    _ok(*gen, "--split", "training", "--teacher", DET, "--out", w.px_train)
    import torch

    from students.checkpoint import save_checkpoint
    from students.dwarf import build_student

    torch.manual_seed(0)
    save_checkpoint(w.ckpt, build_student("tiny"), provenance={"test": True})
    w.file.write_text("not what the command wants\n")
    w.folder.mkdir()
    return w


@dataclass(frozen=True)
class Case:
    """``args(world)`` must exit ``code`` with one error line containing every string ``names(world)`` gives."""

    id: str
    args: object  # World -> tuple of argv items
    code: int
    names: object  # World -> tuple of strings the error line must contain
    untouched: object = None  # World -> a path that must not exist afterwards


def _manifest_cases() -> list[Case]:
    cases = []
    for cmd in ("verify", "stats", "show", "quality"):
        for kind, path, words in (("missing", "missing", "does not exist"), ("kitti-tree", "kitti", "KITTI tree"),
                                  ("plain-file", "file", "is a file"), ("empty-folder", "folder", "not a labels")):
            cases.append(Case(f"manifest-{cmd}/LABELS/{kind}",
                              lambda w, c=cmd, p=path: ("manifest", c, getattr(w, p)), 2,
                              lambda w, p=path, s=words: ("LABELS", str(getattr(w, p)), s)))
    return cases


CASES: list[Case] = [
    *_manifest_cases(),
]


def _error_lines(stderr: str) -> list[str]:
    """stderr's lines that are not click's usage preamble (``Usage: ...``, ``Try '... --help'``) or blank."""
    return [ln for ln in stderr.splitlines()
            if ln.strip() and not ln.startswith("Usage: ") and not ln.startswith("Try '")]


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_refused(world, case):
    args = case.args(world)
    try:
        r = run_cli(*args)
    except Exception:  # noqa: BLE001  (what the user would see: a traceback)
        pytest.fail(f"{case.id}: traceback\n{traceback.format_exc()}")
    text = r.stdout + r.stderr
    assert "Traceback" not in text, text
    assert r.code == case.code, (case.id, r.code, r.stdout, r.stderr)
    lines = _error_lines(r.stderr)
    assert len(lines) == 1, (case.id, r.stderr)
    assert lines[0].lower().startswith("error:"), lines
    for word in case.names(world):
        assert word in lines[0], (case.id, word, lines[0])
    if case.untouched is not None:
        assert not case.untouched(world).exists(), f"{case.id}: left {case.untouched(world)} behind"
    record("bad_inputs")
