"""Cells shared by processes: two `reproduce` commands on one OUT split its cells instead of running one twice.

A cell being run holds ``<cell>/.lock`` (distill.labels.lock.LabelsLock: an flock the kernel drops when its holder
dies, even by SIGKILL). Another process skips that cell and comes back to it after its other cells; by then the
owner has written ``cell.json`` and the cell is read, not re-run. A killed owner's lock is simply taken again:
the cell then resumes its training run from its last checkpoint.

What the cells share (the tree, the labels, the initial weights) is prepared by one process at a time: the
others wait on ``OUT/.lock`` (held_when_free) and then find every step done.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from distill.labels.lock import LabelsLock, LockedError


@contextmanager
def cell_lock(folder: Path) -> Iterator[bool]:
    """Yields True while this process holds ``folder``'s lock, False when another live process holds it."""
    lock = LabelsLock(folder)
    try:
        lock.acquire()
    except LockedError:
        yield False
        return
    try:
        yield True
    finally:
        lock.release()


@contextmanager
def held_when_free(folder: Path, log, what: str, poll_s: float = 10.0) -> Iterator[None]:
    """Hold ``folder``'s lock, waiting while another live process holds it (logged once, as waiting to
    ``what``)."""
    waited = False
    while True:
        with cell_lock(folder) as mine:
            if mine:
                yield
                return
        if not waited:
            log(f"waiting for another process to {what}")
            waited = True
        time.sleep(poll_s)


def run_when_free(tasks: list[Callable[[], dict | None]], log, poll_s: float = 30.0, what: str = "cell(s)",
                  on_done: Callable[[int, int], None] | None = None) -> list:
    """Run every task in order; one that returns None (its cell is another process's) is retried after the rest,
    waiting ``poll_s`` between passes in which nothing could be run (logged as waiting for ``what``).
    ``on_done(done, total)`` is called after each finished task (a progress bar's)."""
    results: list[dict | None] = [None] * len(tasks)
    pending = list(range(len(tasks)))
    while pending:
        left = []
        for i in pending:
            out = tasks[i]()
            if out is None:
                left.append(i)
            else:
                results[i] = out
                if on_done is not None:
                    on_done(sum(r is not None for r in results), len(tasks))
        if left and len(left) == len(pending):
            log(f"waiting for another process to finish {len(left)} {what}")
            time.sleep(poll_s)
        pending = left
    return results  # type: ignore[return-value]
