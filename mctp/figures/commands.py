"""The ``mctp plot`` command (registered by :mod:`mctp.cli`)."""

from __future__ import annotations


def register(sub) -> None:
    """Add the ``plot`` subcommand to the ``mctp`` parser's ``sub``."""
