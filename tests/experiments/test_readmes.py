"""experiments/: every study has a README.md with its question, commands, results and conclusion, the index lists
every study, and every result table of a README is what experiments/readme_tables.py reads off the committed
result files (numbers exactly as the JSON holds them)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from experiments.readme_tables import blocks, render

EXPERIMENTS = Path(__file__).resolve().parents[2] / "experiments"
REPO = EXPERIMENTS.parent
RESERVED = {"tables", "__pycache__"}  # experiments/tables/: the presets' recipe files, not a study
STUDIES = sorted(p.name for p in EXPERIMENTS.iterdir() if p.is_dir() and p.name not in RESERVED)
SECTIONS = ("## Question", "## Commands", "## Results", "## Conclusion")


def test_the_index_lists_every_study_once():
    index = (EXPERIMENTS / "README.md").read_text()
    listed = re.findall(r"^- \[`?([a-z0-9_]+)/?`?\]\(([a-z0-9_]+)/README\.md\)", index, re.M)
    assert [name for name, _ in listed] == [link for _, link in listed]
    assert sorted(name for name, _ in listed) == STUDIES


@pytest.mark.parametrize("study", STUDIES)
def test_each_study_says_what_it_asks_how_it_ran_what_it_found(study):
    text = (EXPERIMENTS / study / "README.md").read_text()
    assert [s for s in SECTIONS if s in text] == list(SECTIONS), study
    for script in re.findall(r"experiments/[a-z0-9_/]+\.py", text):
        assert (REPO / script).is_file(), script
    for result in re.findall(r"`((?:docs/results|experiments|benchmarks/results)/[^`\s]+\.json)`", text):
        assert (REPO / result).is_file(), result


@pytest.mark.parametrize("study", STUDIES)
def test_result_tables_are_read_off_the_committed_files(study):
    for file, rows, columns, written in blocks((EXPERIMENTS / study / "README.md").read_text()):
        assert written == render(file, rows, columns), (study, file, rows)
