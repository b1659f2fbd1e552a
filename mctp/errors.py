"""Errors that mctp raises for bad input, with messages meant for the user."""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class InputError(ValueError):
    """Bad user input: a file, field or entity is wrong.

    The message is one line that names the file, the field and the entity, so that the
    command line can print it as it is and exit with code 2.
    """


def closest_hint(name: str, choices: Iterable[str]) -> str:
    """Return ``"; did you mean 'x'?"`` for the closest known name, or ``""``.

    Parameters
    ----------
    name
        The unknown name the user gave.
    choices
        The names that are known.
    """
    match = difflib.get_close_matches(name, list(choices), n=1, cutoff=0.6)
    return f"; did you mean '{match[0]}'?" if match else ""


class InputWarning(UserWarning):
    """Unusual input that may still be right: one line, ``mctp: warning: ...`` on stderr.

    The command line's ``--strict`` turns it into an error (exit code 2).
    """


class OverrideWarning(UserWarning):
    """A check the user overrode (``--force``): said once on stderr, never an error."""


class SolverError(RuntimeError):
    """A solver ran but found nothing to return (no plan, no conflict-free holds).

    Not the user's input's fault: the command line prints the one-line message and exits
    with code 1 (bad input is :class:`InputError`, exit code 2).
    """


class OutOfTimeError(Exception):
    """Raised by a step of a search (the GA's hold oracle, a holding-problem build given a
    deadline) when the search's time is up before it has an answer: the search goes on
    without it (the GA keeps the individual's hold-free F, marked as not true) and stops."""
