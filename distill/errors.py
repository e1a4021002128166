"""Errors that map onto the CLI's exit codes (docs/cli.md): 0 ok, 1 a missing or broken file (DataError), 2 usage
or config (ConfigError; WrongKindError, an input of the wrong kind, is both), 3 finished and found problems (failed
or unusable samples), 130 interrupted."""

from __future__ import annotations

from distill.labels.errors import ConfigError, DataError, WrongKindError

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_FAILED_SAMPLES = 3
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT), as shells report it

__all__ = ["EXIT_FAILED_SAMPLES", "EXIT_FAILURE", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_USAGE", "ConfigError",
           "DataError", "WrongKindError"]
