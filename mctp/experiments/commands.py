"""The ``mctp experiment`` commands (registered by :mod:`mctp.cli`)."""

from __future__ import annotations


def register(sub) -> None:
    """Add the ``experiment`` subcommands to the ``mctp`` parser's ``sub``."""
