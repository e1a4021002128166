"""``distill teachers list``: every registered source gets a row with its status; opencv is weight-free and
torch-free."""

from __future__ import annotations

import json

from distill.teachers.registry import TEACHERS


def test_teachers_list_json(cli):
    res = cli("teachers", "list", "--json")
    assert res.code == 0, res.stderr
    rows = {r["name"]: r for r in json.loads(res.stdout)}
    assert set(rows) == set(TEACHERS)
    cv = rows["opencv"]
    assert cv["available"] and cv["parameters"] == 0 and cv["components"] == ["d1", "d2", "flow"]
    assert cv["weights_loaded"] and cv["weights_sha256"] is None
    for row in rows.values():  # a broken or missing module is a row with a reason, never a crash
        assert row["available"] or row["reason"].startswith("unavailable: ")
    assert rows["gt"]["input"] == "label files" and rows["gt"]["status"] == "ok"
    assert rows["opencv-raw"]["status"] == "ok"  # the Table 2 proxies
    assert rows["netdef-occ-fill"]["status"].startswith("cannot label: ")


def test_teachers_list_table(cli):
    res = cli("teachers", "list")
    assert res.code == 0, res.stderr
    line = next(x for x in res.stdout.splitlines() if "opencv" in x)
    assert "d1,d2,flow" in line and "none needed" in line and line.rstrip(" │").endswith("ok")
    assert any("netdef-occ-fill" in x and "cannot label" in x for x in res.stdout.splitlines())


def test_missing_teacher_module_is_reported(cli, monkeypatch):
    monkeypatch.setitem(TEACHERS, "ghost", "distill.teachers.no_such_module:Ghost")
    res = cli("teachers", "list", "--json")
    assert res.code == 0, res.stderr
    ghost = next(r for r in json.loads(res.stdout) if r["name"] == "ghost")
    assert not ghost["available"] and "No module named 'distill.teachers.no_such_module'" in ghost["reason"]
