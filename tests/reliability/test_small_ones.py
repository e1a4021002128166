"""The small reliability points: splits reads image data (libpng's stderr captured), --teacher-option parses every
form its messages name, a Ctrl-C of generate says how to resume, one exit-code scheme in every command."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import zlib
from pathlib import Path

import pytest

from distill.labels.errors import ConfigError, DataError
from tests.reliability.figures import record

REPO = Path(__file__).resolve().parents[2]
MV = "data_scene_flow_multiview/training"
BAD = f"{MV}/image_2/000000_01.png"


def corrupt_idat(path: Path) -> None:
    """Flip a byte inside the first IDAT chunk and give the chunk a matching CRC: header, end and CRCs read as
    whole, only inflating the image data shows the damage (what a header check cannot see)."""
    b = bytearray(path.read_bytes())
    i = b.find(b"IDAT")
    n = int.from_bytes(b[i - 4:i], "big")
    b[i + 4 + n // 2] ^= 0xFF
    b[i + 4 + n:i + 8 + n] = zlib.crc32(bytes(b[i:i + 4 + n])).to_bytes(4, "big")
    path.write_bytes(bytes(b))


@pytest.fixture
def tree(tmp_path):
    from tests.generate._tree import make_multiview

    return make_multiview(tmp_path / "kitti", seqs=1, frames=3, w=48, h=32, seed=3)


def _distill(*args, **kw) -> subprocess.CompletedProcess:
    """``distill ARGS`` in a fresh process: its stderr is the terminal's, file descriptor 2 included."""
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    return subprocess.run([sys.executable, "-m", "distill", *map(str, args)], capture_output=True, text=True,
                          env=env, timeout=300, **kw)


def test_png_data_problem_sees_what_the_header_check_cannot(tree):
    from distill.labels.kitti_png import png_data_problem, png_info

    p = tree / BAD
    assert png_data_problem(p) is None
    corrupt_idat(p)
    png_info(p)  # the header and the end still read
    assert "corrupt image data" in png_data_problem(p)


def test_splits_reports_corrupt_image_data_and_no_libpng_line(cli, tree):
    corrupt_idat(tree / BAD)
    import json

    r = _distill("splits", "--root", tree)
    assert r.returncode == 3, r.stdout + r.stderr
    assert "libpng" not in r.stdout + r.stderr and "Traceback" not in r.stderr
    r = _distill("splits", "--root", tree, "--json")
    hits = [p for p in json.loads(r.stdout)["problems"] if BAD in p]
    assert len(hits) == 2 and all("(corrupt image data)" in h for h in hits), hits  # pairs 00 and 01 use it
    fast = _distill("splits", "--root", tree, "--headers-only", "--json")  # a header-only listing cannot see it
    assert not [p for p in json.loads(fast.stdout)["problems"] if BAD in p]
    record("bad_inputs")


def test_decoding_a_corrupt_png_keeps_libpng_off_the_terminal(tree):
    """generate reads the image, libpng says why it fails: the reason is in the failed row, not on fd 2."""
    corrupt_idat(tree / BAD)
    out = tree.parent / "labels"
    r = _distill("generate", "--root", tree, "--split", "multiview", "--teacher", "tests.teachers._teacher:DetTeacher",
                 "--out", out, "--workers", "0")
    assert r.returncode == 3, r.stderr
    assert not [line for line in r.stderr.splitlines() if line.startswith("libpng")], r.stderr  # only ours
    from distill.labels.store import LabelStore

    errors = [row["error"] for row in LabelStore(out).table(status="failed").to_pylist()]
    assert len(errors) == 2 and all("PNG could not be decoded (libpng error:" in e for e in errors), errors
    v = _distill("manifest", "verify", out)
    assert v.returncode == 3, v.stdout  # found problems (failed samples): 3, as splits and generate say them


def test_c_stderr_lines_passes_other_lines_on(capfd):
    from distill.labels.kitti_png import c_stderr_lines

    got: list[str] = []
    with c_stderr_lines(got):
        os.write(2, b"libpng warning: iCCP: known incorrect sRGB profile\nsomething else\n")
    assert got == ["libpng warning: iCCP: known incorrect sRGB profile"]
    assert capfd.readouterr().err == "something else\n"


# --teacher-option: every form the messages name (KEY=VALUE; true/false, an integer, a number, text, a TOML file)


def test_teacher_option_forms_are_parsed_by_their_type(tmp_path):
    from distill.teachers.netdef.adapters import DispNetCSSTeacher
    from distill.teachers.opencv import OpenCVConfig, OpenCVTeacher
    from distill.teachers.options import convert_options
    from distill.teachers.student import StudentTeacher

    for text, want in (("true", True), ("False", False), ("1", True), ("no", False), ("on", True)):
        assert convert_options("n", DispNetCSSTeacher, {"allow_random": text}) == {"allow_random": want}
    assert convert_options("n", DispNetCSSTeacher, {"seed": "7"}) == {"seed": 7}
    assert convert_options("s", StudentTeacher, {"scale": "auto"}) == {"scale": "auto"}  # text stays text
    toml = tmp_path / "ocv.toml"
    toml.write_text("d2_min_weight = 0.5\n[stereo]\nnum_disparities = 32\n")
    cfg = convert_options("opencv", OpenCVTeacher, {"config": str(toml)})["config"]
    assert isinstance(cfg, OpenCVConfig) and cfg.d2_min_weight == 0.5 and cfg.stereo.num_disparities == 32
    for opts, words in (({"allow_random": "maybe"}, "allow_random is true or false"),
                        ({"seed": "x"}, "seed is an integer")):
        with pytest.raises(ConfigError, match=words):
            convert_options("n", DispNetCSSTeacher, opts)
    with pytest.raises(ConfigError, match="config is a TOML file of OpenCVConfig; .* is not a file"):
        convert_options("opencv", OpenCVTeacher, {"config": str(tmp_path / "none.toml")})
    toml.write_text("[stereo]\nnum_disparities = 'many'\n")
    with pytest.raises(ConfigError, match="num_disparities"):
        convert_options("opencv", OpenCVTeacher, {"config": str(toml)})


def test_teacher_option_on_the_command_line(cli, tree, tmp_path):
    from distill.labels.store import LabelStore

    base = ("generate", "--root", tree, "--split", "multiview", "--teacher", "opencv", "--workers", "0")
    r = cli(*base, "--out", tmp_path / "a", "--teacher-option", "nope")
    assert r.code == 2 and "--teacher-option expects KEY=VALUE, got 'nope'" in r.stderr
    r = cli(*base, "--out", tmp_path / "a", "--teacher-option", "k=1")
    assert r.code == 2 and "(its options: config=<a TOML file of OpenCVConfig>)" in r.stderr, r.stderr
    r = cli(*base, "--out", tmp_path / "a", "--teacher-option", "config=x")  # a traceback before
    assert r.code == 2 and "--teacher-option config=x: teacher opencv's config is a TOML file" in r.stderr, r.stderr
    assert not (tmp_path / "a").exists()
    toml = tmp_path / "ocv.toml"
    toml.write_text("[stereo]\nnum_disparities = 32\n")
    assert cli(*base, "--out", tmp_path / "b", "--teacher-option", f"config={toml}").code == 0
    assert cli(*base, "--out", tmp_path / "c").code == 0
    hash_b = {r["config_hash"] for r in LabelStore(tmp_path / "b").table().to_pylist()}
    hash_c = {r["config_hash"] for r in LabelStore(tmp_path / "c").table().to_pylist()}
    assert len(hash_b) == 1 and hash_b != hash_c  # the file's config is the one that labelled


# Ctrl-C


def test_interrupted_generate_says_so_and_how_to_resume(tmp_path):
    r = _distill("synth", tmp_path / "k", "--preset", "test", "--num-sequences", "2", "--frames", "21")
    assert r.returncode == 0, r.stderr
    out = tmp_path / "labels"
    args = ["generate", "--root", str(tmp_path / "k"), "--split", "multiview", "--teacher", "opencv", "--out",
            str(out), "--workers", "0", "--shard-size", "2"]
    env = {**os.environ, "PYTHONPATH": str(REPO), "OMP_NUM_THREADS": "1"}
    p = subprocess.Popen([sys.executable, "-m", "distill", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, env=env)
    deadline = time.monotonic() + 120
    while not list((out / "manifest" / "fragments").glob("*.samples.parquet")) and time.monotonic() < deadline:
        time.sleep(0.05)  # interrupt once something is committed and before the end
    p.send_signal(signal.SIGINT)
    _, err = p.communicate(timeout=120)
    if p.returncode == 0:
        pytest.skip("generate finished before the interrupt arrived")
    assert p.returncode == 130, err
    import shlex

    assert err.strip().splitlines()[-1] == (f"error: interrupted; what was committed is kept: resume with "
                                            f"`{shlex.join(['distill', *args])}`"), err
    again = _distill(*args)
    assert again.returncode == 0 and "labelled" in again.stdout, again.stderr
    assert _distill("manifest", "verify", out).returncode == 0


def test_interrupted_line_per_command():
    from distill.cli.app import interrupted_line

    assert interrupted_line(["train", "--out", "r"]).endswith("`distill train --out r --resume`")
    assert interrupted_line(["train", "--out", "r", "--resume"]).endswith("`distill train --out r --resume`")
    assert interrupted_line(["manifest", "repair", "L"]).endswith("`distill manifest repair L`")
    assert interrupted_line(["eval", "--root", "k"]) == "interrupted"


# exit codes: 1 a missing or broken file, 2 usage (an option, or an input of the wrong kind), 3 found problems


def _cases(tmp_path, tree, labels):
    afile = tmp_path / "afile"
    afile.write_text("x")
    nope = tmp_path / "nope"
    out = tmp_path / "o"
    return [
        (("splits", "--root", nope), 1), (("splits", "--root", afile), 2), (("splits", "--root", labels), 2),
        (("generate", "--root", nope, "--teacher", "opencv", "--out", out), 1),
        (("generate", "--root", labels, "--teacher", "opencv", "--out", out), 2),
        (("generate", "--root", tree, "--teacher", "nope", "--out", out), 2),
        (("manifest", "verify", nope), 1), (("manifest", "verify", tree), 2), (("manifest", "verify", afile), 2),
        (("manifest", "show", nope), 1), (("manifest", "stats", tree), 2), (("manifest", "repair", tree), 2),
        (("manifest", "verify", labels, "--root", nope), 1), (("manifest", "verify", labels, "--root", afile), 2),
        (("train", "--schedule", "px", "--root", nope, "--labels", labels, "--out", out, "--dry-run"), 1),
        (("train", "--schedule", "px", "--root", afile, "--labels", labels, "--out", out, "--dry-run"), 2),
        (("predict", "--checkpoint", nope, "--root", tree, "--split", "training", "--out", out), 1),
        (("predict", "--checkpoint", afile, "--root", tree, "--split", "training", "--out", out), 1),
        (("predict", "--checkpoint", tree, "--root", tree, "--split", "training", "--out", out), 2),
        (("eval", "--root", nope, "--pred", tree), 1), (("eval", "--root", afile, "--pred", tree), 2),
        (("eval", "--root", labels, "--pred", tree), 2),
        (("show", "--root", nope, "--seq", "0", "--out", out / "x.png"), 1),
        (("show", "--root", labels, "--seq", "0", "--out", out / "x.png"), 2),
        (("report", nope, "--out", out), 1), (("report", afile, "--out", out), 2), (("report", tree, "--out", out), 2),
        (("synth", afile), 2), (("synth", out, "--noise", "nan"), 2),
        (("teachers", "import", "raft", nope, "--out", out / "r.safetensors"), 1),
        (("student", "info", "--variant", "nope"), 2),
    ]


def test_exit_codes_mean_the_same_in_every_command(cli, tree, tmp_path):
    labels = tmp_path / "labels"
    assert cli("generate", "--root", tree, "--split", "multiview", "--teacher", "tests.teachers._teacher:DetTeacher",
               "--out", labels, "--workers", "0").code == 0
    wrong = []
    for args, want in _cases(tmp_path, tree, labels):
        r = cli(*args)
        lines = r.stderr.strip().splitlines()
        if r.code != want or len(lines) != 1 or not lines[0].startswith("error: "):
            wrong.append((args[:2], want, r.code, r.stderr[-300:]))
    assert not wrong, wrong
    assert not (tmp_path / "o").exists()
    record("bad_inputs")


def test_the_wrong_kind_is_a_usage_error_and_still_a_data_error(tmp_path):
    from distill.kitti.layout import locate
    from distill.labels.errors import WrongKindError

    (tmp_path / "f").write_text("x")
    with pytest.raises(WrongKindError, match="KITTI root is not a folder") as e:
        locate(tmp_path / "f")
    assert isinstance(e.value, ConfigError) and isinstance(e.value, DataError)
