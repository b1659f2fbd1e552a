"""``mctp solve`` (the bilevel plan of a scenario) and ``mctp hold`` (re-solve its holds)."""

from __future__ import annotations

import argparse
from pathlib import Path

from mctp.cli.output import report_plan
from mctp.cli.parser import parse_params


def register(sub) -> None:
    """Add ``solve`` and ``hold`` to the ``mctp`` parser's ``sub``."""
    from mctp.solvers.registry import UPPER_BACKENDS

    p = sub.add_parser("solve", help="plan a scenario: allocation, routes, trajectories")
    p.add_argument("scenario")
    p.add_argument("--upper", default="deap", help=f"one of {', '.join(UPPER_BACKENDS)}")
    p.add_argument("--lower", default="none",
                   help="holding backend: highs, cbc, cpsat, greedy, or none (no "
                        "deconfliction)")
    p.add_argument("--loop-lower", default=None,
                   help="holding backend inside the GA's fitness (default: --lower; none: "
                        "only the final plan is deconflicted)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--time-limit", type=float, default=None, help="upper level, seconds")
    p.add_argument("--lower-time-limit", type=float, default=None,
                   help="final lower solve, seconds (default: --time-limit, else 60)")
    p.add_argument("--param", action="append", metavar="KEY=VALUE",
                   help="backend parameter, e.g. population=200 (repeatable)")
    p.add_argument("-o", "--output", required=True, help="PLAN.json")
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser("hold", help="re-solve the holding times of a plan's routes")
    p.add_argument("scenario")
    p.add_argument("plan", help="PLAN.json (its holds are discarded)")
    p.add_argument("--lower", required=True, help="highs, cbc, cpsat or greedy")
    p.add_argument("--time-limit", type=float, default=None, help="seconds (default 60)")
    p.add_argument("-o", "--output", required=True, help="PLAN2.json")
    p.set_defaults(func=cmd_hold)


def cmd_solve(args: argparse.Namespace) -> int:
    """Solve a scenario end to end and write its plan file."""
    from mctp.bilevel import solve
    from mctp.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    schedule = solve(scenario, upper=args.upper, lower=args.lower, seed=args.seed,
                     time_limit_s=args.time_limit, params=parse_params(args.param),
                     progress=True, loop_lower=args.loop_lower,
                     lower_time_limit_s=args.lower_time_limit)
    schedule.save(args.output)
    return report_plan(scenario, schedule, f"{args.upper} / {args.lower} (seed {args.seed})",
                       args.output)


def cmd_hold(args: argparse.Namespace) -> int:
    """Re-solve the holds of a plan file's routes."""
    from mctp.bilevel import hold
    from mctp.models.schedule import load_schedule
    from mctp.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    schedule = hold(scenario, load_schedule(args.plan), args.lower,
                    time_limit_s=args.time_limit, progress=True)
    schedule.save(args.output)
    return report_plan(scenario, schedule, f"routes of {Path(args.plan).name}, holds by "
                       f"{args.lower}", args.output)
