"""What every ``mctp`` command shares to refuse silent wrong answers.

- ``--strict``: unusual input (:class:`mctp.errors.InputWarning`, e.g. from
  :mod:`mctp.scenario.plausibility`) becomes an error with exit code 2 instead of a one-line
  warning on stderr;
- ``--force``: a plan made for another scenario (:mod:`mctp.plans.plan_binding`) is
  checked anyway;
- a closed output pipe (``mctp validate ... | head``) ends the command quietly.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import sys
import warnings
from collections.abc import Iterator

from mctp.errors import InputWarning, OverrideWarning

#: Exit code after the output pipe closed: 128 + SIGPIPE, as the shell reports it.
BROKEN_PIPE_EXIT = 141


def at_least_one(text: str) -> int:
    """An ``argparse`` type: an integer >= 1 (else a one-line usage error)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got '{text}'") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got '{text}'")
    return value


def add_strict(parser) -> None:
    """Add ``--strict`` to a subcommand that loads a scenario."""
    parser.add_argument("--strict", action="store_true",
                        help="treat plausibility warnings (unusual values) as errors")


def add_no_cache(parser) -> None:
    """Add ``--no-cache`` to a subcommand that builds geometry through the cache."""
    parser.add_argument("--no-cache", action="store_true",
                        help="build the network and legs afresh (no geometry cache)")


def add_force(parser) -> None:
    """Add ``--force`` to a subcommand that reads a plan against a scenario."""
    parser.add_argument("--force", action="store_true",
                        help="check a plan made for another scenario (or an edited copy) "
                             "anyway")


@contextlib.contextmanager
def input_warnings(strict: bool) -> Iterator[None]:
    """Print mctp's warnings as ``mctp: warning: ...`` lines; with ``strict`` raise them.

    Under ``strict`` an :class:`InputWarning` is raised as an exception (the command line
    turns it into exit code 2); :class:`OverrideWarning` (``--force``) is only printed.
    """
    shown = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, InputWarning | OverrideWarning):
            sys.stderr.write(f"mctp: warning: {' '.join(str(message).split())}\n")
        else:
            shown(message, category, filename, lineno, file, line)

    with warnings.catch_warnings():
        warnings.simplefilter("error" if strict else "always", InputWarning)
        warnings.simplefilter("always", OverrideWarning)
        warnings.showwarning = show
        yield


def quiet_broken_pipe() -> int:
    """After a closed output pipe: point stdout at /dev/null (so that the interpreter's
    last flush stays quiet) and return :data:`BROKEN_PIPE_EXIT`."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # stdout without a file descriptor (captured)
        pass
    finally:
        os.close(devnull)
    return BROKEN_PIPE_EXIT


def console():
    """A rich Console whose closed output pipe raises :class:`BrokenPipeError`, which the
    command line turns into a quiet exit (:func:`quiet_broken_pipe`); rich's own handling
    exits with code 1, which ``mctp validate`` uses for an invalid plan."""
    from rich.console import Console

    class PipeConsole(Console):
        def on_broken_pipe(self) -> None:
            raise BrokenPipeError

    return PipeConsole()
