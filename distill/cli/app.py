"""The typer app. Commands live one per module in ``distill/cli/``; this file only dispatches.

Each command module defines ``register(app: typer.Typer) -> None`` and imports its heavy
dependencies (torch, dask, cv2) inside the command, so ``distill --help`` stays fast.
"""

from __future__ import annotations

import contextlib
import errno
import importlib
import os
import pkgutil
import signal
import sys
from pathlib import Path

import typer

from distill.errors import EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_USAGE, ConfigError
from distill.version import __version__

app = typer.Typer(
    name="distill",
    help="Distil stereo/flow teachers into a DWARF scene-flow student on KITTI 2015.\n\n"
    "Exit codes: 0 ok, 1 a missing or broken file, 2 usage or config error (an input of the wrong kind "
    "included), 3 finished and found problems (failed or unusable samples), 130 interrupted.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    # Plain click help for every command and group (they inherit this): rich markup would swallow bracketed
    # text such as the TOML sections "[train]" and "[loop]".
    rich_markup_mode=None,
    context_settings={"help_option_names": ["-h", "--help"]},  # every command inherits both
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"distill {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_version, is_eager=True, help="Print the version."),
) -> None:
    """Distil stereo/flow teachers into a DWARF scene-flow student on KITTI 2015."""


def _register_commands() -> None:
    # The command modules sit beside this file; reading the folder (not the package) keeps `distill.cli` out of
    # the import graph of its own app.
    for info in sorted(pkgutil.iter_modules([str(Path(__file__).parent)]), key=lambda m: m.name):
        if info.name.startswith("_") or info.name == "app":
            continue
        module = importlib.import_module(f"distill.cli.{info.name}")
        module.register(app)


_register_commands()


def err(message: str) -> None:
    """Print an error line on stderr (data goes to stdout, messages to stderr)."""
    typer.echo(f"error: {message}", err=True)


def os_error_line(e: OSError) -> str:
    """``PATH: reason (ECODE)`` for an OSError that escaped a command (its own text when it names no errno)."""
    if not isinstance(e.errno, int) or e.errno not in errno.errorcode:
        return str(e)
    where = f"{e.filename}: " if e.filename is not None else ""
    return f"{where}{e.strerror or os.strerror(e.errno)} ({errno.errorcode[e.errno]})"


# Commands that a Ctrl-C leaves resumable, and what their command line needs to resume (rerun as it is, or with
# --resume): the interrupted line names the exact command.
RESUMABLE = {("generate",): (), ("train",): ("--resume",), ("manifest", "repair"): ()}


def interrupted_line(args: list[str]) -> str:
    """What a Ctrl-C of ``distill ARGS`` says: "interrupted", and for a resumable command the command that
    resumes it (the same line, plus --resume for train)."""
    import shlex

    for words, extra in RESUMABLE.items():
        if tuple(args[:len(words)]) == words:
            again = [*args, *(e for e in extra if e not in args)]
            return f"interrupted; what was committed is kept: resume with `{shlex.join(['distill', *again])}`"
    return "interrupted"


def main() -> None:
    """Console entry point: run the app, turning known errors into messages and exit codes."""
    from distill.labels.errors import DataError
    from distill.labels.schema import LabelError

    if hasattr(signal, "SIGXFSZ"):  # past a file-size limit a write fails with EFBIG instead of killing the process
        with contextlib.suppress(ValueError):  # main() called off the main thread (tests) keeps the default
            signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    try:
        # standalone_mode=False makes click *return* a typer.Exit's code instead of exiting with it.
        rc = app(standalone_mode=False)
    except SystemExit:
        raise
    except typer.Exit as e:
        sys.exit(e.exit_code)
    except ConfigError as e:
        err(str(e))
        sys.exit(EXIT_USAGE)
    except (DataError, LabelError, FileNotFoundError) as e:
        err(str(e))
        sys.exit(EXIT_FAILURE)
    except OSError as e:  # the OS refused something outside the atomic writes (a folder, the lock file)
        err(os_error_line(e))
        sys.exit(EXIT_FAILURE)
    except KeyboardInterrupt:
        err(interrupted_line(sys.argv[1:]))
        sys.exit(EXIT_INTERRUPTED)
    except Exception as e:
        # click's usage errors (no such command, bad option) carry their own exit code (2). typer >= 0.20
        # vendors click as typer._click, so match by behaviour, not by the `click` package's classes.
        if callable(getattr(e, "format_message", None)) and isinstance(getattr(e, "exit_code", None), int):
            # one style for every refusal: "error: <what>", the option named, as the library's own errors
            err(e.format_message())
            sys.exit(e.exit_code)
        if type(e).__name__ == "Abort":
            err("aborted")
            sys.exit(EXIT_FAILURE)
        raise
    if rc == EXIT_INTERRUPTED:  # typer turns a Ctrl-C (KeyboardInterrupt) into a silent return of 130
        err(interrupted_line(sys.argv[1:]))
    sys.exit(rc if isinstance(rc, int) else 0)
