"""The argument parser class of every ``mctp`` command, and ``--param KEY=VALUE`` pairs."""

from __future__ import annotations

import argparse
import json
import sys

from mctp.cli.guards import at_least_one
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


def add_sparse_sizes(parser) -> None:
    """Add ``--nearest K`` and ``--station-nearest S``: the scenario's ``[flight_data]``
    sizes of sparse flight data, overridden for this run."""
    parser.add_argument("--nearest", type=at_least_one, metavar="K",
                        help="sparse flight data: build each terminal's legs to and from its "
                             "K nearest terminals (default: the scenario's [flight_data] "
                             "nearest, else 12 up to 200 tasks and 20 above)")
    parser.add_argument("--station-nearest", type=at_least_one, metavar="S",
                        help="sparse flight data: build each task's legs to and from its S "
                             "nearest stations (default: [flight_data] station_nearest, "
                             "else 4 up to 200 tasks and 5 above)")


def with_sparse_sizes(scenario, args: argparse.Namespace):
    """``scenario`` with ``--nearest`` / ``--station-nearest`` (when given) as its
    ``[flight_data]`` settings."""
    import dataclasses

    change = {name: getattr(args, name) for name in ("nearest", "station_nearest")
              if getattr(args, name, None) is not None}
    if not change:
        return scenario
    return dataclasses.replace(scenario, flight_data=dataclasses.replace(
        scenario.flight_data, **change))
