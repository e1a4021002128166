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
from tests.generate._tree import make_multiview
from tests.kitti.kitti_trees import scene_flow_split
from tests.reliability._bad_numbers import NUMBER_CASES, NUMBER_CONFIGS
from tests.reliability.figures import record

DET = "tests.teachers._teacher:DetTeacher"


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

    from distill.student import build_student
    from distill.student.checkpoint import save_checkpoint

    torch.manual_seed(0)
    save_checkpoint(w.ckpt, build_student("tiny"), provenance={"test": True})
    w.file.write_text("not what the command wants\n")
    w.folder.mkdir()
    return w


@dataclass(frozen=True)
class Case:
    """``args(world, new)`` must exit ``code`` with one error line containing every string ``names(world, new)``
    gives; ``new`` is a path of the case's own that does not exist and must still not exist afterwards (the
    output the refused command was asked to create)."""

    id: str
    code: int
    args: object  # (World, Path) -> tuple of argv items
    names: object  # (World, Path) -> tuple of strings the error line must contain


def _manifest_cases() -> list[Case]:
    cases = []
    for cmd in ("verify", "stats", "show", "quality", "repair"):
        for kind, path, code, words in (("missing", "missing", 1, "does not exist"),
                                        ("kitti-tree", "kitti", 2, "KITTI tree"),
                                        ("plain-file", "file", 2, "is a file"),
                                        ("empty-folder", "folder", 2, "not a labels")):
            cases.append(Case(f"manifest-{cmd}/LABELS/{kind}", code,
                              lambda w, n, c=cmd, p=path: ("manifest", c, getattr(w, p)),
                              lambda w, n, p=path, s=words: ("LABELS", str(getattr(w, p)), s)))
    cases += [
        Case("manifest-show/--sequences/malformed", 2,
             lambda w, n: ("manifest", "show", w.labels, "--sequences", "a-b"), lambda w, n: ("--sequences", "a-b")),
        Case("manifest-repair/--workers/negative", 2, lambda w, n: ("manifest", "repair", w.labels, "--workers", "-1"),
             lambda w, n: ("--workers",)),
        Case("manifest-repair/--root/missing", 1, lambda w, n: ("manifest", "repair", w.labels, "--root", w.missing),
             lambda w, n: ("--root", "does not exist")),
        Case("manifest-show/--status/unknown", 2, lambda w, n: ("manifest", "show", w.labels, "--status", "bogus"),
             lambda w, n: ("--status", "bogus")),
    ]
    return cases


def _gen(w: World, out: Path, *extra) -> tuple:
    return ("generate", "--root", w.kitti, "--split", "multiview", "--teacher", DET, "--out", out, "--workers", "0",
            *extra)


def _generate_cases() -> list[Case]:
    return [
        Case("generate/--out/a-file", 2, lambda w, n: _gen(w, w.file), lambda w, n: ("--out", "is a file")),
        Case("generate/--out/under-a-file", 2, lambda w, n: _gen(w, w.under_file),
             lambda w, n: ("--out", str(w.file), "is a file")),
        Case("generate/--teacher/unimportable-module", 2, lambda w, n: _gen(w, n, "--teacher", "no_such_mod:Cls"),
             lambda w, n: ("--teacher no_such_mod:Cls", "cannot import")),
        Case("generate/--teacher/missing-class", 2,
             lambda w, n: _gen(w, n, "--teacher", "tests.teachers._teacher:Nope"), lambda w, n: ("has no class",)),
        Case("generate/--teacher/unknown-name", 2, lambda w, n: _gen(w, n, "--teacher", "opencvv"),
             lambda w, n: ("unknown teacher 'opencvv'",)),
        Case("generate/--teacher/gt-on-multiview", 2, lambda w, n: _gen(w, n, "--teacher", "gt"),
             lambda w, n: ("--teacher gt", "multiview")),
        Case("generate/--scheduler/garbage", 2, lambda w, n: _gen(w, n, "--workers", "1", "--scheduler", "garbage"),
             lambda w, n: ("--scheduler", "garbage")),
        Case("generate/--scheduler/port-out-of-range", 2,
             lambda w, n: _gen(w, n, "--workers", "1", "--scheduler", "tcp://127.0.0.1:99999"),
             lambda w, n: ("--scheduler", "99999")),
        Case("generate/--teacher-option/not-taken", 2, lambda w, n: _gen(w, n, "--teacher-option", "foo=1"),
             lambda w, n: ("--teacher-option foo", "takes no option")),
        Case("generate/--teacher-option/malformed", 2, lambda w, n: _gen(w, n, "--teacher-option", "noequals"),
             lambda w, n: ("--teacher-option", "KEY=VALUE")),
        Case("generate/--teacher-option/wrong-type", 2, lambda w, n: _gen(w, n, "--teacher-option", "scale=abc"),
             lambda w, n: ("scale", "abc")),
        Case("generate/--teacher-weights/not-taken", 2, lambda w, n: _gen(w, n, "--teacher-weights", w.file),
             lambda w, n: ("--teacher-weights", "takes no weights")),
        Case("generate/--teacher-weights/missing", 1, lambda w, n: _gen(w, n, "--teacher-weights", w.missing),
             lambda w, n: ("--teacher-weights", "does not exist")),
        Case("generate/--teacher-option/gt-takes-none", 2,
             lambda w, n: ("generate", "--root", w.kitti, "--split", "training", "--teacher", "gt", "--out", n,
                           "--teacher-option", "a=1"),
             lambda w, n: ("--teacher gt takes no",)),
        Case("generate/--sequences/outside-the-tree", 2, lambda w, n: _gen(w, n, "--sequences", "500-600"),
             lambda w, n: ("--sequences 500-600", "has no sequence")),
        Case("generate/--sequences/malformed", 2, lambda w, n: _gen(w, n, "--sequences", "x"),
             lambda w, n: ("--sequences", "'x'")),
        Case("generate/--sequences/backwards", 2, lambda w, n: _gen(w, n, "--sequences", "5-1"),
             lambda w, n: ("--sequences", "backwards")),
        Case("generate/--batch-size/zero", 2, lambda w, n: _gen(w, n, "--batch-size", "0"),
             lambda w, n: ("--batch-size", "0")),
        Case("generate/--batch-size/negative", 2, lambda w, n: _gen(w, n, "--batch-size", "-1"),
             lambda w, n: ("--batch-size", "-1")),
        Case("generate/--batch-size/wrong-type", 2, lambda w, n: _gen(w, n, "--batch-size", "abc"),
             lambda w, n: ("--batch-size",)),
        Case("generate/--shard-size/zero", 2, lambda w, n: _gen(w, n, "--shard-size", "0"),
             lambda w, n: ("--shard-size", "0")),
        Case("generate/--workers/negative", 2, lambda w, n: _gen(w, n, "--workers", "-1"),
             lambda w, n: ("--workers", "-1")),
        Case("generate/--split/unknown", 2, lambda w, n: _gen(w, n, "--split", "bogus"),
             lambda w, n: ("--split", "bogus")),
        Case("generate/--device/unknown", 2, lambda w, n: _gen(w, n, "--device", "gpu"),
             lambda w, n: ("--device", "gpu")),
        Case("generate/--drop-unselected/without-overwrite", 2,
             lambda w, n: _gen(w, n, "--sequences", "0", "--drop-unselected"),
             lambda w, n: ("--drop-unselected", "--overwrite")),
        Case("generate/--root/missing", 1, lambda w, n: _gen(w, n, "--root", w.missing),
             lambda w, n: (str(w.missing), "does not exist")),
        Case("generate/--root/a-file", 2, lambda w, n: _gen(w, n, "--root", w.file),
             lambda w, n: (str(w.file), "not a folder")),
        Case("generate/--root/not-a-kitti-tree", 2, lambda w, n: _gen(w, n, "--root", w.folder),
             lambda w, n: (str(w.folder), "no KITTI split")),
    ]


def _train(w: World, out: Path, *extra, dry: bool = True) -> tuple:
    return ("train", "--schedule", "gt", "--root", w.kitti, "--gt-labels", w.gt, "--preset", "smoke",
            "--variant", "tiny", "--out", out, *(("--dry-run",) if dry else ()), *extra)


# [train]/[loop] TOML snippets with a value of the wrong type or out of range, and the key the error names
BAD_CONFIGS = {
    "batch-wrong-type": ('[train]\nbatch = "x"\n', "[train] batch"),
    "batch-negative": ("[train]\nbatch = -1\n", "[train] batch"),
    "batch-zero": ("[train]\nbatch = 0\n", "[train] batch"),
    "steps-zero": ("[train]\nsteps = 0\n", "[train] steps"),
    "crop-wrong-type": ('[train]\ncrop = [1, "a"]\n', "[train] crop"),
    "lr0-zero": ("[train]\nlr0 = 0\n", "[train] lr0"),
    "zoom_p-above-1": ("[train]\nzoom_p = 2\n", "[train] zoom_p"),
    "ema-one": ("[train]\nema = 1.0\n", "[train] ema"),
    "stage2_lr-bool": ("[train]\nstage2_lr = true\n", "[train] stage2_lr"),
    "seed-wrong-type": ('[loop]\nseed = "a"\n', "[loop] seed"),
    "ckpt_every-negative": ("[loop]\nckpt_every = -1\n", "[loop] ckpt_every"),
    "unknown-key": ("[train]\nbatchsize = 4\n", "unknown config keys"),
    "not-toml": ("garbage [[[", "cannot read TOML"),
    **NUMBER_CONFIGS,
}


def _config(w: World, name: str) -> Path:
    path = w.base / "configs" / f"{name}.toml"
    path.parent.mkdir(exist_ok=True)
    path.write_text(BAD_CONFIGS[name][0])
    return path


def _train_cases() -> list[Case]:
    cases = [Case(f"train/--config/{name}", 2, lambda w, n, k=name: _train(w, n, "--config", _config(w, k)),
                  lambda w, n, k=name: (f"{k}.toml", BAD_CONFIGS[k][1])) for name in BAD_CONFIGS]
    return cases + [
        Case("train/--config/missing", 2, lambda w, n: _train(w, n, "--config", w.missing),
             lambda w, n: (str(w.missing),)),
        Case("train/--seed/negative", 2, lambda w, n: _train(w, n, "--seed", "-5", dry=False),
             lambda w, n: ("--seed", "-5")),
        Case("train/--seed/wrong-type", 2, lambda w, n: _train(w, n, "--seed", "abc"), lambda w, n: ("--seed",)),
        Case("train/--workers/negative", 2, lambda w, n: _train(w, n, "--workers", "-1"),
             lambda w, n: ("--workers", "-1")),
        Case("train/--gt-labels/another-source", 2, lambda w, n: _train(w, n, "--gt-labels", w.px_train),
             lambda w, n: ("--gt-labels", str(w.px_train), "source det")),
        Case("train/--gt-labels/missing", 1, lambda w, n: _train(w, n, "--gt-labels", w.missing),
             lambda w, n: ("--gt-labels", "does not exist")),
        Case("train/--gt-labels/kitti-tree", 2, lambda w, n: _train(w, n, "--gt-labels", w.kitti),
             lambda w, n: ("--gt-labels", "KITTI tree")),
        Case("train/--gt-labels/plain-file", 2, lambda w, n: _train(w, n, "--gt-labels", w.file),
             lambda w, n: ("--gt-labels", "is a file")),
        Case("train/--gt-labels/not-given", 2,
             lambda w, n: ("train", "--schedule", "gt", "--root", w.kitti, "--out", n, "--dry-run"),
             lambda w, n: ("needs --gt-labels",)),
        Case("train/--labels/missing", 1, lambda w, n: _train(w, n, "--schedule", "px", "--labels", w.missing),
             lambda w, n: ("--labels", "does not exist")),
        Case("train/--val-sequences/outside-the-tree", 2, lambda w, n: _train(w, n, "--val-sequences", "99"),
             lambda w, n: ("--val-sequences 99", "has no sequence")),
        Case("train/--train-sequences/outside-the-tree", 2,
             lambda w, n: _train(w, n, "--train-sequences", "500-600"),
             lambda w, n: ("--train-sequences 500-600", "has no sequence")),
        Case("train/--images/shard-without-images", 2, lambda w, n: _train(w, n, "--images", "shard"),
             lambda w, n: ("--images shard", "holds no images")),
        Case("train/--images/unknown", 2, lambda w, n: _train(w, n, "--images", "bogus"),
             lambda w, n: ("--images", "bogus")),
        Case("train/--out/a-file", 2, lambda w, n: _train(w, w.file), lambda w, n: ("--out", "is a file")),
        Case("train/--out/under-a-file", 2, lambda w, n: _train(w, w.under_file), lambda w, n: ("--out", "is a file")),
        Case("train/--init/missing", 1, lambda w, n: _train(w, n, "--init", w.missing),
             lambda w, n: ("--init", "does not exist")),
        Case("train/--init/not-a-checkpoint", 1, lambda w, n: _train(w, n, "--init", w.file),
             lambda w, n: ("--init", "not a checkpoint")),
        Case("train/--schedule/unknown", 2, lambda w, n: _train(w, n, "--schedule", "bogus"),
             lambda w, n: ("--schedule", "bogus")),
        Case("train/--variant/unknown", 2, lambda w, n: _train(w, n, "--variant", "huge"),
             lambda w, n: ("--variant", "huge")),
        Case("train/--preset/unknown", 2, lambda w, n: _train(w, n, "--preset", "huge"),
             lambda w, n: ("--preset", "huge")),
        Case("train/--root/not-given", 2,
             lambda w, n: ("train", "--schedule", "gt", "--gt-labels", w.gt, "--out", n, "--dry-run"),
             lambda w, n: ("needs --root",)),
    ]


def _predict(w: World, out: Path, *extra) -> tuple:
    return ("predict", "--checkpoint", w.ckpt, "--root", w.kitti, "--out", out, *extra)


def _other_cases() -> list[Case]:
    gt_dir = lambda w: w.kitti / "data_scene_flow" / "training"  # noqa: E731
    return [
        Case("predict/--checkpoint/missing", 1, lambda w, n: _predict(w, n, "--checkpoint", w.missing),
             lambda w, n: ("--checkpoint", "does not exist")),
        Case("predict/--checkpoint/not-a-checkpoint", 1, lambda w, n: _predict(w, n, "--checkpoint", w.file),
             lambda w, n: ("--checkpoint", "not a checkpoint")),
        Case("predict/--checkpoint/a-folder", 2, lambda w, n: _predict(w, n, "--checkpoint", w.folder),
             lambda w, n: ("--checkpoint", "is a folder")),
        Case("predict/--out/a-file", 2, lambda w, n: _predict(w, w.file), lambda w, n: ("--out", "is a file")),
        Case("predict/--sequences/outside-the-tree", 2, lambda w, n: _predict(w, n, "--sequences", "500-600"),
             lambda w, n: ("--sequences 500-600", "has no sequence")),
        Case("predict/--precision/unknown", 2, lambda w, n: _predict(w, n, "--precision", "fp8"),
             lambda w, n: ("--precision", "fp8")),
        Case("predict/--variant/other-than-stored", 2, lambda w, n: _predict(w, n, "--variant", "full"),
             lambda w, n: (str(w.ckpt), "variant 'tiny'")),
        Case("eval/--pred/missing", 1, lambda w, n: ("eval", "--gt", gt_dir(w), "--pred", w.missing),
             lambda w, n: ("--pred", "does not exist")),
        Case("eval/--gt/a-file", 2, lambda w, n: ("eval", "--gt", w.file, "--pred", w.folder),
             lambda w, n: ("--gt", "is a file")),
        Case("eval/--pred/not-a-submission", 1, lambda w, n: ("eval", "--gt", gt_dir(w), "--pred", w.folder),
             lambda w, n: (str(w.folder), "holds none of")),
        Case("eval/--write-stats/a-file", 2,
             lambda w, n: ("eval", "--gt", gt_dir(w), "--pred", w.folder, "--write-stats", w.file),
             lambda w, n: ("--write-stats", "is a file")),
        Case("eval/--threads/zero", 2, lambda w, n: ("eval", "--gt", gt_dir(w), "--pred", w.folder, "--threads", "0"),
             lambda w, n: ("--threads",)),
        Case("eval/--root/and-gt", 2, lambda w, n: ("eval", "--root", w.folder, "--gt", gt_dir(w), "--pred", w.folder),
             lambda w, n: ("--root", "--gt", "one of them")),
        Case("eval/--root/no-training-split", 2, lambda w, n: ("eval", "--root", w.folder, "--pred", w.folder),
             lambda w, n: ("--root",)),
        Case("show/--out/a-folder", 2, lambda w, n: ("show", "--labels", w.labels, "--id", "x", "--out", w.folder),
             lambda w, n: ("--out", "is a folder")),
        Case("show/--out/under-a-file", 2,
             lambda w, n: ("show", "--labels", w.labels, "--id", "x", "--out", w.under_file / "p.png"),
             lambda w, n: ("--out", "is a file")),
        Case("show/--labels/missing", 1, lambda w, n: ("show", "--labels", w.missing, "--id", "x", "--out", n),
             lambda w, n: ("--labels", "does not exist")),
        Case("show/--id/unknown", 2, lambda w, n: ("show", "--labels", w.labels, "--id", "nope", "--out", n),
             lambda w, n: ("nope",)),
        Case("show/--id/not-given", 2, lambda w, n: ("show", "--labels", w.labels, "--out", n),
             lambda w, n: ("--id",)),
        Case("show/--seq/negative", 2, lambda w, n: ("show", "--gt", gt_dir(w), "--seq", "-1", "--out", n),
             lambda w, n: ("--seq",)),
        Case("show/--cols/zero", 2, lambda w, n: ("show", "--gt", gt_dir(w), "--seq", "0", "--cols", "0", "--out", n),
             lambda w, n: ("--cols",)),
        Case("show/--gt/missing", 1, lambda w, n: ("show", "--gt", w.missing, "--seq", "0", "--out", n),
             lambda w, n: ("--gt", "does not exist")),
        Case("synth/OUT/a-file", 2, lambda w, n: ("synth", w.file, "--preset", "test"), lambda w, n: ("is a file",)),
        Case("synth/OUT/under-a-file", 2, lambda w, n: ("synth", w.under_file, "--preset", "test"),
             lambda w, n: (str(w.file), "is a file")),
        Case("synth/--num-sequences/zero", 2, lambda w, n: ("synth", n, "--preset", "test", "--num-sequences", "0"),
             lambda w, n: ("--num-sequences",)),
        Case("synth/--width/negative", 2, lambda w, n: ("synth", n, "--preset", "test", "--width", "-5"),
             lambda w, n: ("--width", "-5")),
        Case("synth/--frames/too-few", 2, lambda w, n: ("synth", n, "--preset", "test", "--frames", "1"),
             lambda w, n: ("--frames",)),
        Case("synth/--preset/unknown", 2, lambda w, n: ("synth", n, "--preset", "bogus"),
             lambda w, n: ("--preset", "bogus")),
        Case("splits/--root/missing", 1, lambda w, n: ("splits", "--root", w.missing),
             lambda w, n: (str(w.missing), "does not exist")),
        Case("splits/--root/a-file", 2, lambda w, n: ("splits", "--root", w.file), lambda w, n: ("not a folder",)),
        Case("splits/--root/not-a-kitti-tree", 2, lambda w, n: ("splits", "--root", w.folder),
             lambda w, n: ("no KITTI split",)),
        Case("student-info/--variant/unknown", 2, lambda w, n: ("student", "info", "--variant", "huge"),
             lambda w, n: ("--variant", "huge")),
        Case("student-info/--size/malformed", 2, lambda w, n: ("student", "info", "--size", "abc"),
             lambda w, n: ("--size", "abc")),
        Case("student-info/--size/zero", 2, lambda w, n: ("student", "info", "--size", "0x0"),
             lambda w, n: ("--size", "0x0")),
        Case("teachers-import/NAME/unknown", 2, lambda w, n: ("teachers", "import", "bogus", w.missing, "--out", n),
             lambda w, n: ("bogus",)),
        Case("teachers-import/CHECKPOINT/missing", 1,
             lambda w, n: ("teachers", "import", "netdef-dispnet-css", w.missing, "--out", n),
             lambda w, n: (str(w.missing), "not found")),
        Case("teachers-import/--out/a-folder", 2,
             lambda w, n: ("teachers", "import", "netdef-dispnet-css", w.missing, "--out", w.folder),
             lambda w, n: ("--out", "is a folder")),
        Case("reproduce/--out/a-file", 2, lambda w, n: ("reproduce", "table2", "--out", w.file),
             lambda w, n: ("--out", "is a file")),
        Case("reproduce/--seeds/zero", 2, lambda w, n: ("reproduce", "table2", "--out", n, "--seeds", "0"),
             lambda w, n: ("--seeds", "0")),
        Case("reproduce/--threads/negative", 2,
             lambda w, n: ("reproduce", "gt-scarcity", "--out", n, "--threads", "-1"),
             lambda w, n: ("--threads", "-1")),
        Case("reproduce/--teacher/unimportable", 2,
             lambda w, n: ("reproduce", "table2", "--out", n, "--teacher", "no_such_mod:Cls"),
             lambda w, n: ("--teacher", "cannot import")),
        Case("reproduce/--teacher-weights/not-taken", 2,
             lambda w, n: ("reproduce", "table2", "--out", n, "--teacher", "opencv", "--teacher-weights", w.file),
             lambda w, n: ("--teacher-weights", "takes no weights")),
        Case("reproduce/--preset/unknown", 2, lambda w, n: ("reproduce", "table2", "--out", n, "--preset", "huge"),
             lambda w, n: ("--preset", "huge")),
    ]


def _cuda_cases() -> list[Case]:
    """--device cuda where this machine has none (skipped on a machine with CUDA: there it is honoured)."""
    return [
        Case("generate/--device/cuda-absent", 2, lambda w, n: _gen(w, n, "--device", "cuda"),
             lambda w, n: ("--device cuda", "no CUDA device")),
        Case("train/--device/cuda-absent", 2, lambda w, n: _train(w, n, "--device", "cuda"),
             lambda w, n: ("--device cuda", "no CUDA device")),
        Case("predict/--device/cuda-absent", 2, lambda w, n: _predict(w, n, "--device", "cuda"),
             lambda w, n: ("--device cuda", "no CUDA device")),
        Case("reproduce/--device/cuda-absent", 2,
             lambda w, n: ("reproduce", "table2", "--out", n, "--device", "cuda"),
             lambda w, n: ("--device cuda", "no CUDA device")),
    ]


# the command column of _bad_numbers.NUMBER_CASES: (World, new path, *extra argv) -> argv
_COMMANDS = {
    "synth": lambda w, n, *x: ("synth", n, "--preset", "test", *x),
    "generate": _gen,
    "train": lambda w, n, *x: _train(w, n, *x),
    "table2": lambda w, n, *x: ("reproduce", "table2", "--out", n, *x),
    "gt-scarcity": lambda w, n, *x: ("reproduce", "gt-scarcity", "--out", n, *x),
    "eval": lambda w, n, *x: ("eval", "--gt", w.kitti / "data_scene_flow" / "training", "--pred", w.folder, *x),
    "repair": lambda w, n, *x: ("manifest", "repair", w.labels, *x),
    "student-info": lambda w, n, *x: ("student", "info", *x),
}


def _number_cases() -> list[Case]:
    return [Case(cid, 2, lambda w, n, c=cmd, x=extra: _COMMANDS[c](w, n, *x), lambda w, n, m=names: m)
            for cid, cmd, extra, names in NUMBER_CASES]


CASES: list[Case] = [*_manifest_cases(), *_generate_cases(), *_train_cases(), *_other_cases(), *_cuda_cases(),
                     *_number_cases()]


def _error_lines(stderr: str) -> list[str]:
    """stderr's lines that are not click's usage preamble (``Usage: ...``, ``Try '... --help'``) or blank."""
    return [ln for ln in stderr.splitlines()
            if ln.strip() and not ln.startswith("Usage: ") and not ln.startswith("Try '")]


def _has_cuda() -> bool:
    import torch

    return torch.cuda.is_available()


@pytest.mark.parametrize("case", CASES, ids=[c.id for c in CASES])
def test_bad_input_refused(world, case):
    if "cuda-absent" in case.id and _has_cuda():
        pytest.skip("this machine has a CUDA device")
    new = world.base / "new" / case.id.replace("/", "_")
    args = case.args(world, new)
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
    for word in case.names(world, new):
        assert word in lines[0], (case.id, word, lines[0])
    assert not new.exists(), f"{case.id}: left {new} behind"
    record("bad_inputs")
