"""`distill demo OUT`: registered, documented, and refusing what cannot work before it starts.

The demo itself (about 1.5 min on 2 cores) runs in `make demo`, not here.
"""

from __future__ import annotations


def test_demo_is_registered(cli):
    r = cli("demo", "--help")
    assert r.code == 0 and "OUT" in r.stdout and "--student" in r.stdout
    assert "demo" in cli("--help").stdout


def test_demo_refuses_a_file_as_out(cli, tmp_path):
    out = tmp_path / "a-file"
    out.write_text("not a folder")
    r = cli("demo", out)
    assert r.code == 2
    assert r.stderr.strip().splitlines() == [f"error: OUT {out}: is a file, not a folder"]
    assert out.read_text() == "not a folder"


def test_demo_refuses_an_unknown_student_before_any_step(cli, tmp_path):
    r = cli("demo", tmp_path / "out", "--student", "tiny-synthtic")
    assert r.code == 2 and r.stderr.startswith("error: --student 'tiny-synthtic'"), r.stderr
    assert "== 1/9" not in r.stderr and not (tmp_path / "out").exists()


def test_demo_without_out_is_a_usage_error(cli):
    assert cli("demo").code == 2
