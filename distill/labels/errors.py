"""The one error type for bad data files: it always names the file and the problem."""

from __future__ import annotations

from pathlib import Path


class DataError(ValueError):
    """A data file is missing, unreadable or malformed.

    Args:
        path: the offending file (or folder).
        problem: what is wrong with it, in words a user can act on.
    """

    def __init__(self, path: str | Path, problem: str) -> None:
        self.path = Path(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")


class ConfigError(ValueError):
    """A bad option, config value or combination of them: a usage error (exit code 2).

    Lives in the bottom layer so that every package can raise it; ``distill.errors`` re-exports it.
    """
