"""Figures of the reliability suite (kills survived, inputs tried, flips detected), summed over xdist workers.

Tests call :func:`record`; each process appends JSON lines to a file in a folder the controlling pytest
process creates (its path travels to xdist workers in an env var, set before they start). The
controller prints the sums in ``pytest_terminal_summary``. Registered from tests/conftest.py.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections import defaultdict
from pathlib import Path

ENV = "DISTILL_RELIABILITY_FIGURES"
LABELS = {
    "kills": "generate SIGKILLs survived (resumed, verified, labels equal)",
    "kill_points": "  of which at named fault points",
    "kill_random": "  of which at random moments",
    "train_kills": "train SIGKILLs survived (weights identical)",
    "lock_races": "concurrent generate runs refused by the lock",
    "distributed_faults": "distributed faults survived (2 dask workers, rerun, labels equal)",
    "reader_snapshots": "label-set snapshots read while generate appends (all consistent)",
    "bad_inputs": "bad-input kinds refused (message names the file, non-zero exit)",
    "provenance": "runs from a moved tree (train, iterate, resume from the new root)",
    "repairs": "damaged label sets repaired (verify ok, labels equal)",
    "repair_kills": "interrupted repairs finished (SIGKILL, SIGINT; verify failed until then, labels equal)",
    "fuzz_parsers": "parsers fuzzed (arbitrary bytes, damaged files; hypothesis)",
    "fuzz_examples": "  examples run, each a DataError naming the file or a valid value",
    "flips_tried": "single-byte flips in shard data chunks",
    "flips_detected": "  detected by manifest verify",
    "flips_detected_read": "  detected by the reader alone (fletcher32)",
    "security": "security checks passed",
    "os_faults": "OS refusals answered in one error line (exit 1, state kept)",
}


def record(key: str, n: int = 1) -> None:
    """Add ``n`` to figure ``key`` (no-op when the suite runs without the plugin, e.g. a bare import)."""
    folder = os.environ.get(ENV)
    if not folder or not Path(folder).is_dir():
        return
    with open(Path(folder) / f"{os.getpid()}.jsonl", "a") as f:
        f.write(json.dumps({"key": key, "n": n}) + "\n")


def totals(folder: str | Path) -> dict[str, int]:
    out: dict[str, int] = defaultdict(int)
    for p in Path(folder).glob("*.jsonl"):
        for line in p.read_text().splitlines():
            if line.strip():
                rec = json.loads(line)
                out[rec["key"]] += int(rec["n"])
    return dict(out)


def pytest_configure(config) -> None:
    if hasattr(config, "workerinput") or os.environ.get(ENV):  # an xdist worker: the controller made the folder
        return
    folder = tempfile.mkdtemp(prefix="distill-reliability-")
    os.environ[ENV] = folder
    config._distill_figures = folder


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    folder = getattr(config, "_distill_figures", None)
    if folder is None:
        return
    t = totals(folder)
    shutil.rmtree(folder, ignore_errors=True)
    if not t:
        return
    tr = terminalreporter
    tr.section("reliability figures")
    for key, label in LABELS.items():
        if key in t:
            tr.write_line(f"{label:66s} {t[key]}")
    for key in sorted(set(t) - set(LABELS)):
        tr.write_line(f"{key:66s} {t[key]}")
    tr.write_line(f"(JSON) {json.dumps(t, sort_keys=True)}")
