"""A rich progress bar on stderr (samples, samples/s, ETA); plain and quiet when asked."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager


@contextmanager
def progress(total: int, quiet: bool = False) -> Iterator[Callable[[int], None]]:
    """Yields ``advance(n)``: call it with the number of samples just finished."""
    if quiet or total == 0:
        yield lambda n: None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

    console = Console(stderr=True)

    class Rate(TextColumn):
        def render(self, task):  # samples/s since the start (tasks finish a shard at a time)
            from rich.text import Text

            speed = task.completed / task.elapsed if task.elapsed else 0.0
            return Text(f"{speed:.2f} samples/s")

    bar = Progress(TextColumn("generate"), BarColumn(), MofNCompleteColumn(), Rate(""), TextColumn("ETA"),
                   TimeRemainingColumn(), console=console, transient=False)
    with bar:
        tid = bar.add_task("generate", total=total)
        yield lambda n: bar.advance(tid, n)
