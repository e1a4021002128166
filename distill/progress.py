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


@contextmanager
def progress(label: str, total: int, unit: str = "samples", quiet: bool = False) -> Iterator[Callable[[int], None]]:
    """Yields ``advance(n)``: call it with the number of units just finished (a no-op when no bar is shown)."""
    if not shown(quiet, total):
        yield lambda n: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn
    from rich.text import Text

    class Rate(TextColumn):
        def render(self, task):  # units/s since the start (work finishes in chunks: a shard, a logged step)
            speed = task.completed / task.elapsed if task.elapsed else 0.0
            return Text(f"{speed:.2f} {unit}/s")

    bar = Progress(TextColumn(label), BarColumn(), MofNCompleteColumn(), Rate(""), TextColumn("ETA"),
                   TimeRemainingColumn(), console=Console(stderr=True), transient=False)
    with bar:
        task = bar.add_task(label, total=total)
        yield lambda n: bar.advance(task, n)


@contextmanager
def counter(label: str, unit: str = "samples", quiet: bool = False) -> Iterator[Callable[[int, int], None]]:
    """Yields ``update(done, total)`` for work whose total is known only once it starts (a callback's arguments);
    the bar is the one of :func:`progress`, opened at the first call."""
    if not shown(quiet):
        yield lambda done, total: None
        return
    state: dict = {}
    try:
        def update(done: int, total: int) -> None:
            if "advance" not in state:
                state["cm"] = progress(label, total, unit)
                state["advance"] = state["cm"].__enter__()
            state["advance"](done - state.get("done", 0))
            state["done"] = done

        yield update
    finally:
        if "cm" in state:
            state["cm"].__exit__(None, None, None)
