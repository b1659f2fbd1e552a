"""``mctp conflicts`` and ``mctp validate``: what a plan or two trajectories get wrong."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from mctp.cli.guards import add_force, add_strict
from mctp.cli.output import console, dump_json
from mctp.errors import InputError


def register(sub) -> None:
    """Add ``conflicts`` and ``validate`` to the ``mctp`` parser's ``sub``."""
    p = sub.add_parser("conflicts", help="forbidden offsets of two trajectories, or a plan's "
                                         "conflict report",
                       description="mctp conflicts pair A.json B.json --separation R [--json]  "
                                   "|  mctp conflicts SCENARIO.toml PLAN.json [--json]")
    p.add_argument("first", help="'pair', or SCENARIO.toml")
    p.add_argument("second", help="A.json (pair) or PLAN.json")
    p.add_argument("third", nargs="?", help="B.json (pair)")
    p.add_argument("--separation", type=float, help="separation (m), for pair")
    p.add_argument("--json", action="store_true")
    add_strict(p)
    add_force(p)
    p.set_defaults(func=cmd_conflicts)

    p = sub.add_parser("validate", help="check a plan independently of the solvers")
    p.add_argument("scenario")
    p.add_argument("plan", help="PLAN.json (mctp.plan/1)")
    p.add_argument("--dt", type=float, default=0.1, help="separation sampling step (s)")
    p.add_argument("--json", action="store_true")
    add_strict(p)
    add_force(p)
    p.set_defaults(func=cmd_validate)


def outward(intervals, digits: int = 6) -> list[list[float]]:
    """Intervals rounded outward to ``10**-digits`` (floor the low end, ceil the high):
    a forbidden interval written to JSON never loses a hair of what it forbids."""
    import math

    scale = 10.0 ** digits
    return [[math.floor(float(lo) * scale) / scale, math.ceil(float(hi) * scale) / scale]
            for lo, hi in intervals]


def cmd_conflicts(args: argparse.Namespace) -> int:
    """Forbidden offsets of a trajectory pair, or the conflict report of a plan file."""
    from mctp.geometry.conflicts.offsets import conflict_report, forbidden_offsets
    from mctp.geometry.flight.trajectory import Trajectory
    from mctp.scenario.definition import ConflictRules

    if args.first == "pair":
        if args.separation is None:
            raise InputError("conflicts pair: --separation R is required")
        a, b = Trajectory.load(args.second), Trajectory.load(args.third)
        rules = ConflictRules(separation_m=args.separation)
        intervals = forbidden_offsets(a, b, rules)
        if args.json:
            dump_json({"forbidden_offsets_s": outward(intervals)})
        else:
            console().print(f"{len(intervals)} forbidden interval(s) of B's departure minus "
                            f"A's: " + ", ".join(f"[{lo:.3f}, {hi:.3f}]" for lo, hi in intervals))
        return 0
    if args.third is not None:
        raise InputError("conflicts: give SCENARIO.toml PLAN.json, or pair A.json B.json")
    from mctp.plans.plan_binding import load_plan_for
    from mctp.plans.schedule import timelines
    from mctp.scenario.definition import load_scenario

    scenario = load_scenario(args.first)
    report = conflict_report(timelines(load_plan_for(scenario, args.second, args.force)),
                             scenario.conflicts)
    if args.json:
        dump_json(report.to_json())
    else:
        for c in report.to_json()["conflicts"]:
            console().print(c)
        console().print(f"{report.count} conflict(s)")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    """The independent check of a plan file: exit 0 when valid, 1 with its violations."""
    from mctp.plans.plan_binding import load_plan_for
    from mctp.plans.validate import validate
    from mctp.scenario.definition import load_scenario

    scenario = load_scenario(args.scenario)
    report = validate(scenario, load_plan_for(scenario, args.plan, args.force), dt_s=args.dt)
    if args.json:
        dump_json(report.to_json())
    elif report.valid:
        console().print(f"valid: {Path(args.plan).name} passes every check "
                        f"({report.checked['uavs']} drones, separation sampled every "
                        f"{args.dt:g} s)")
    else:
        for v in report.violations:
            sys.stdout.write(f"{v.rule}: {v.message}\n")
        sys.stdout.write(f"{len(report.violations)} violation(s)\n")
    return 0 if report.valid else 1
