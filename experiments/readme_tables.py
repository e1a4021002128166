"""The result tables of the studies' README.md files, read off the committed result files (never typed in).

A table is a block of a README whose first line names what it shows::

    <!-- table docs/results/cpu_lr_check/px.json runs: lr0 | F1-All=final_scores.F1-All -->
    | lr0 | F1-All |
    |---|---|
    | 0.0001 | 30.33 |
    <!-- /table -->

FILE (relative to the repository root), then PATH: the rows (a list, or a dict whose entries are the rows, its
key as column ``@key`` and its value as ``@value``; ``.`` for the whole file as one row), then the columns, each
``HEADER=PATH`` or a PATH (its own header). A path's steps are dict keys or list indices (``-1``: the last),
joined by dots. Values are the JSON's own (``json.dumps``: numbers exactly as stored); a missing one reads ``–``.

    python experiments/readme_tables.py experiments/*/README.md    # (re)writes every block from its first line

tests/experiments/test_readmes.py checks that every block is what this writes.
"""

from __future__ import annotations

import json
import re
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
BLOCK = re.compile(r"^<!-- table (\S+) (\S+): (.*?) -->\n(.*?)^<!-- /table -->$", re.S | re.M)
MISSING = "–"


def _step(obj, key: str):
    if isinstance(obj, list):
        return obj[int(key)]
    return obj[key]


def lookup(obj, path: str):
    """The value at ``path`` (dot-separated keys and list indices) of ``obj``; KeyError/IndexError when absent."""
    if path == ".":
        return obj
    for key in path.split("."):
        obj = _step(obj, key)
    return obj


def _cell(row, path: str) -> str:
    try:
        value = lookup(row, path)
    except (KeyError, IndexError, TypeError, ValueError):
        return MISSING
    if value is None:
        return MISSING
    return value if isinstance(value, str) else json.dumps(value, ensure_ascii=False)


def render(file: str, rows_path: str, columns: str, repo: Path = REPO) -> str:
    """The markdown table (header, rule, one line per row) that the block line names."""
    data = json.loads((repo / file).read_text())
    rows = lookup(data, rows_path)
    if isinstance(rows, dict) and rows_path != ".":
        rows = [{"@key": k, "@value": v, **(v if isinstance(v, dict) else {})} for k, v in rows.items()]
    elif rows_path == "." or not isinstance(rows, list):
        rows = [rows]
    cols = [c.strip().split("=", 1) if "=" in c else [c.strip(), c.strip()] for c in columns.split(" | ")]
    lines = ["| " + " | ".join(h for h, _ in cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(_cell(r, p) for _, p in cols) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def blocks(text: str) -> list[tuple[str, str, str, str]]:
    """(file, rows path, columns, the table as written) of every block of a README."""
    return [m.groups() for m in BLOCK.finditer(text)]


def rewrite(text: str, repo: Path = REPO) -> str:
    """``text`` with every block's table written from its first line."""
    return BLOCK.sub(lambda m: f"<!-- table {m[1]} {m[2]}: {m[3]} -->\n{render(m[1], m[2], m[3], repo)}"
                               "<!-- /table -->", text)


def main(argv: list[str] | None = None) -> int:
    for name in argv if argv is not None else sys.argv[1:]:
        path = Path(name)
        path.write_text(rewrite(path.read_text()))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
