"""docs/cli.md's option table is the CLI's: every option of every command is in it, under the commands that take it.

A new option, or an old name put to another command, fails here until the table says what it means there: one
option name per meaning across commands.
"""

from __future__ import annotations

import re
from pathlib import Path

DOC = Path(__file__).resolve().parents[2] / "docs" / "cli.md"
HEADING = "## Options: one name, one meaning"


def cli_options() -> dict[str, set[str]]:
    """Option name -> the commands (``train``, ``reproduce table2``, ...) that take it; ``--help`` left out."""
    import typer

    from distill.cli import app

    found: dict[str, set[str]] = {}

    def walk(command, path: list[str]) -> None:
        subs = getattr(command, "commands", None)
        for param in command.params:
            if getattr(param, "param_type_name", "") == "option":
                for name in param.opts:
                    found.setdefault(name, set()).add(" ".join(path) or "distill")
        for name, sub in (subs or {}).items():
            walk(sub, [*path, name])

    walk(typer.main.get_command(app), [])
    return found


def documented() -> dict[str, set[str]]:
    """The table under HEADING: option -> its commands (the third column, comma-separated)."""
    text = DOC.read_text(encoding="utf-8")
    assert HEADING in text, f"{DOC} has no section {HEADING!r}"
    table = text.split(HEADING, 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0].startswith("`-"):
            rows[cells[0].strip("`")] = {c.strip().strip("`") for c in cells[2].split(",")}
    return rows


def test_every_option_is_in_the_table_under_its_commands():
    actual, table = cli_options(), documented()
    assert len(actual) > 50 and "--root" in actual
    missing = sorted(set(actual) - set(table))
    stale = sorted(set(table) - set(actual))
    assert not missing, f"options without a row in {DOC.name}: {missing}"
    assert not stale, f"rows in {DOC.name} for options no command has: {stale}"
    wrong = {o: (sorted(actual[o]), sorted(table[o])) for o in actual if actual[o] != table[o]}
    assert not wrong, f"commands of these options (actual, documented) differ: {wrong}"


def test_the_table_parser_reads_rows(tmp_path, monkeypatch):
    doc = tmp_path / "cli.md"
    doc.write_text(f"# x\n\n{HEADING}\n\n| option | meaning | commands |\n|---|---|---|\n"
                   "| `--root` | a root | `generate`, `reproduce table2` |\n\n## next\n| `--x` | y | `z` |\n")
    monkeypatch.setattr(f"{__name__}.DOC", doc)
    assert documented() == {"--root": {"generate", "reproduce table2"}}


def test_a_name_means_one_thing():
    """Counts and ids never share a name: --sequences takes ids everywhere, counts have their own names."""
    actual = cli_options()
    assert "synth" not in actual["--sequences"] and "--num-sequences" in actual
    assert "--gt-sequences" not in actual and "--weights" not in actual
    meanings = {o: m for o, m, _ in _rows()}
    assert re.search(r"\bids\b", meanings["--sequences"]) and "count" in meanings["--num-sequences"]


def _rows() -> list[tuple[str, str, str]]:
    text = DOC.read_text(encoding="utf-8").split(HEADING, 1)[1].split("\n## ", 1)[0]
    out = []
    for line in text.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0].startswith("`-"):
            out.append((cells[0].strip("`"), cells[1], cells[2]))
    return out


def test_dash_h_is_help_on_every_command(cli):
    commands = sorted({c for cs in cli_options().values() for c in cs} - {"distill"})
    assert len(commands) >= 14
    for command in commands:
        r = cli(*command.split(), "-h")
        assert r.code == 0 and r.stdout.startswith("Usage: ") and "--help" in r.stdout, (command, r.stderr)
