"""Progress of long work on stderr: a count, a rate and an ETA on a terminal; nothing otherwise.

    with progress("train", total_steps, "steps", quiet=as_json) as advance:
        ...
        advance(n)          # n more units done

Quiet when asked (``--json``), when there is nothing to count, and when stderr is not a terminal (a log file or a
pipe gets the commands' plain lines only).
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager


def shown(quiet: bool = False, total: int = 1) -> bool:
    """Whether a bar is drawn: not quiet, something to count, and stderr a terminal."""
    return not quiet and total > 0 and sys.stderr.isatty()


def _bar(label: str, unit: str):
    """The rich progress bar on stderr: label, bar, done/total, units/s since the start, ETA."""
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
    from rich.text import Text

    class Rate(TextColumn):
        def render(self, task):  # units/s since the start (work finishes in chunks: a shard, a logged step)
            speed = task.completed / task.elapsed if task.elapsed else 0.0
            return Text(f"{speed:.2f} {unit}/s")

    return Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), Rate(""), TextColumn("ETA"),
                    TimeRemainingColumn(), console=Console(stderr=True), transient=False)


@contextmanager
def progress(label: str, total: int, unit: str = "samples", quiet: bool = False) -> Iterator[Callable[[int], None]]:
    """Yields ``advance(n)``: call it with the number of units just finished (a no-op when no bar is shown)."""
    if not shown(quiet, total):
        yield lambda n: None
        return
    with _bar(label, unit) as bar:
        task = bar.add_task(label, total=total)
        yield lambda n: bar.advance(task, n)


@contextmanager
def counter(label: str, unit: str = "samples", quiet: bool = False) -> Iterator[Callable[[int, int], None]]:
    """Yields ``update(done, total)`` for work whose total is known only once it starts (a callback's arguments).
    The bar is drawn from the first call on, so a refusal before any work stays one line."""
    if not shown(quiet):
        yield lambda done, total: None
        return
    bar = _bar(label, unit)
    task = bar.add_task(label, total=None, start=False)

    def update(done: int, total: int) -> None:
        bar.start()  # a no-op after the first call
        bar.start_task(task)
        bar.update(task, completed=done, total=total)

    try:
        yield update
    finally:
        bar.stop()
