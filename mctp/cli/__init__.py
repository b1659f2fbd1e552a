"""The ``mctp`` command line: one module per command family.

Each module in :data:`COMMAND_MODULES` has a ``register(sub)`` function that adds its
subcommands to the top-level parser's ``sub`` (``sub.add_parser(...)``, with
``set_defaults(func=...)``; a ``func`` returns the exit code). To add a command family,
write such a module (in this package, or beside the code it drives, as
:mod:`mctp.cli.experiment` and :mod:`mctp.cli.plot` do) and add its
``module:function`` entry here, where it should appear in ``mctp --help``.

Bad input prints one line on stderr (``mctp: error: ...`` naming the file, field or
entity) and exits with code 2; a solver that finds nothing (:class:`~mctp.errors.SolverError`)
prints one line and exits with code 1; neither shows a traceback.
"""

from __future__ import annotations

import importlib
import sys

from mctp.cli.guards import input_warnings, quiet_broken_pipe
from mctp.cli.parser import Parser
from mctp.errors import InputError, InputWarning, SolverError

#: ``module:function`` of every command family's ``register(sub)``, in ``--help`` order.
COMMAND_MODULES = (
    "mctp.cli.demo:register",
    "mctp.cli.city:register",
    "mctp.cli.scenario:register",
    "mctp.cli.geometry:register",
    "mctp.cli.solve:register",
    "mctp.cli.checks:register",
    "mctp.cli.robustness:register",
    "mctp.cli.solvers:register",
    "mctp.cli.experiment:register",
    "mctp.cli.plot:register",
    "mctp.cli.geo:register",
    "mctp.cli.solvers:register_bench",
)


def build_parser() -> Parser:
    """The ``mctp`` argument parser with all its subcommands."""
    parser = Parser(prog="mctp", description="Multi-UAV cooperative trajectory planning.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    for entry in COMMAND_MODULES:
        module, _, function = entry.partition(":")
        getattr(importlib.import_module(module), function)(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the ``mctp`` command; return its exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        with input_warnings(getattr(args, "strict", False)):
            code = args.func(args)
            sys.stdout.flush()
        return code
    except BrokenPipeError:  # `mctp validate ... | head`: the reader is gone
        return quiet_broken_pipe()
    except InputWarning as exc:  # raised by --strict
        sys.stderr.write(f"mctp: error: {exc} (--strict)\n")
        return 2
    except InputError as exc:
        sys.stderr.write(f"mctp: error: {exc}\n")
        return 2
    except SolverError as exc:
        sys.stderr.write(f"mctp: error: {exc}\n")
        return 1
    except OSError as exc:
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        sys.stderr.write(f"mctp: error: {where}{exc.strerror or exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("mctp: interrupted\n")
        return 130
