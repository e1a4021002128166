"""Named fault points for crash and full-disk drills (tests/reliability): inert unless an env var asks.

``DISTILL_FAULT_POINT`` holds a comma-separated list of ``NAME[@N][=ACTION]``: on the N-th time (default 1)
this process passes ``fault_point(NAME)``, ACTION happens. Actions: ``kill`` (default: SIGKILL this process,
i.e. a crash with no clean-up at all) and ``enospc`` (raise OSError ENOSPC, as a full disk would).

Points placed in the code (additive one-liners, see docs/reliability.md):
    teacher          distill/generate/worker.py  after teacher.predict of a batch, before the shard is written
    shard-write      distill/labels/shard.py   after each sample's datasets are written to the temporary shard
    shard-renamed    distill/labels/shard.py   after os.replace of the shard, before the manifest commit
    commit           distill/labels/manifest.py  between a task's shard fragment and its sample fragment
    parquet-write    distill/labels/manifest.py  temporary Parquet file written, before its os.replace
    compact          distill/labels/manifest.py  compacted tables written, before CURRENT is replaced
    compact-current  distill/labels/manifest.py  CURRENT replaced, before the folded fragments are deleted
    repair-journal   distill/generate/repair.py  the repair's journal written, before any row or shard changes
    repair-marked    distill/generate/repair.py  the damaged shards' rows committed as failed, before compaction
    repair-commit    distill/generate/journal.py  every journalled sample relabelled, before the journal is removed
"""

from __future__ import annotations

import errno
import os
import signal

ENV = "DISTILL_FAULT_POINT"
_hits: dict[str, int] = {}


def _parse(spec: str) -> dict[str, tuple[int, str]]:
    out = {}
    for item in filter(None, (s.strip() for s in spec.split(","))):
        name, _, action = item.partition("=")
        name, _, nth = name.partition("@")
        out[name] = (int(nth) if nth else 1, action or "kill")
    return out


def fault_point(name: str) -> None:
    """Do nothing, unless DISTILL_FAULT_POINT names this point and this is the chosen hit."""
    spec = os.environ.get(ENV)
    if not spec:
        return
    want = _parse(spec).get(name)
    if want is None:
        return
    _hits[name] = _hits.get(name, 0) + 1
    if _hits[name] != want[0]:
        return
    if want[1] == "enospc":
        raise OSError(errno.ENOSPC, f"No space left on device (simulated at fault point {name})")
    os.kill(os.getpid(), signal.SIGKILL)
