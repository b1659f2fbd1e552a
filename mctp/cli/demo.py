"""``mctp demo``: the main job on the built-in paper-virtual scenario (:mod:`mctp.cli.demo_job`)."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    """Add ``demo`` to the ``mctp`` parser's ``sub``."""
    p = sub.add_parser("demo", help="the main job on the built-in paper-virtual scenario")
    p.add_argument("-o", "--output", default="out/demo", help="output folder")
    p.add_argument("--seed", type=int, default=7)
    p.set_defaults(func=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    """Run :func:`mctp.cli.demo_job.run_demo` into ``--output``."""
    from mctp.cli.demo_job import run_demo
    from mctp.cli.output import console

    run_demo(args.output, seed=args.seed, console=console())
    return 0
