"""The argument parser class of every ``mctp`` command, and ``--param KEY=VALUE`` pairs."""

from __future__ import annotations

import argparse
import json
import sys

from mctp.errors import InputError


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"mctp: error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(2)


def add_group(sub, name: str, help_text: str):
    """A command group ``mctp NAME ...`` under ``sub``; returns its own subparsers."""
    return sub.add_parser(name, help=help_text).add_subparsers(
        dest=f"{name.replace('-', '_')}_command", required=True, parser_class=Parser)


def parse_params(pairs: list[str] | None) -> dict:
    """``key=value`` options as a dict, values parsed as JSON where they parse."""
    out: dict = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise InputError(f"--param: expected key=value, got '{pair}'")
        try:
            out[key] = json.loads(value)
        except json.JSONDecodeError:
            out[key] = value
    return out
