"""Errors that map onto the CLI's exit codes (docs/design.md) (0 ok, 1 failure, 2 usage/config, 3 failed samples)."""

from __future__ import annotations

from distill.labels.errors import ConfigError, DataError

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_FAILED_SAMPLES = 3
EXIT_INTERRUPTED = 130  # Ctrl-C (128 + SIGINT), as shells report it

__all__ = ["EXIT_FAILED_SAMPLES", "EXIT_FAILURE", "EXIT_INTERRUPTED", "EXIT_OK", "EXIT_USAGE", "ConfigError",
           "DataError"]
