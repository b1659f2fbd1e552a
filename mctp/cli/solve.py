"""``mctp solve`` (the bilevel plan of a scenario) and ``mctp hold`` (re-solve its holds)."""

from __future__ import annotations

import argparse
from pathlib import Path

from mctp.cli.guards import add_force, add_no_cache, add_strict
from mctp.cli.output import report_plan
from mctp.cli.parser import add_sparse_sizes, parse_params, with_sparse_sizes


def backend_name(level: str, with_none: bool = False):
    """An argparse ``type`` checking a backend name against the registry as it is when
    the command line is parsed (so its error lists the choices and the closest one)."""
    from mctp.errors import InputError
    from mctp.solvers.registry import get_lower, get_upper

    def check(name: str) -> str:
        if with_none and name == "none":
            return name
        try:
            (get_upper if level == "upper" else get_lower)(name)
        except InputError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        return name

    check.__name__ = f"{level} solver"
    return check


def register(sub) -> None:
    """Add ``solve`` and ``hold`` to the ``mctp`` parser's ``sub``."""
    from mctp.solvers.registry import UPPER_BACKENDS, backend_names

    lowers = ", ".join(backend_names("lower"))
    loop = ", ".join(name for name, b in UPPER_BACKENDS.items() if b.holds_in_search)
    p = sub.add_parser("solve", help="plan a scenario: allocation, routes, trajectories")
    p.add_argument("scenario")
    p.add_argument("--upper", default="deap", type=backend_name("upper"),
                   help=f"one of {', '.join(backend_names('upper'))}")
    p.add_argument("--lower", default="none", type=backend_name("lower", with_none=True),
                   help=f"holding backend: {lowers}, or none (no deconfliction)")
    p.add_argument("--loop-lower", default=None, type=backend_name("lower", with_none=True),
                   help=f"holding backend inside the search of {loop or 'no upper backend'}"
                        " (default: --lower; none: only the final plan is deconflicted)")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--time-limit", type=float, default=None, help="upper level, seconds")
    p.add_argument("--lower-time-limit", type=float, default=None,
                   help="final lower solve, seconds (default: --time-limit, else 60)")
    p.add_argument("--param", action="append", metavar="KEY=VALUE",
                   help="backend parameter, e.g. population=200 (repeatable)")
    p.add_argument("-o", "--output", required=True, help="PLAN.json")
    add_no_cache(p)
    add_sparse_sizes(p)
    add_strict(p)
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser("hold", help="re-solve the holding times of a plan's routes")
    p.add_argument("scenario")
    p.add_argument("plan", help="PLAN.json (its holds are discarded)")
    p.add_argument("--lower", required=True, type=backend_name("lower"),
                   help=f"one of {lowers}")
    p.add_argument("--time-limit", type=float, default=None, help="seconds (default 60)")
    p.add_argument("-o", "--output", required=True, help="PLAN2.json")
    add_no_cache(p)
    add_sparse_sizes(p)
    add_strict(p)
    add_force(p)
    p.set_defaults(func=cmd_hold)


def cmd_solve(args: argparse.Namespace) -> int:
    """Solve a scenario end to end and write its plan file."""
    from mctp.pipeline.bilevel import solve
    from mctp.pipeline.warmup import warm_upper_kernels
    from mctp.scenario.definition import load_scenario

    scenario = with_sparse_sizes(load_scenario(args.scenario), args)
    warm_upper_kernels(args.upper)  # first run: the GA compiles while the geometry builds
    schedule = solve(scenario, upper=args.upper, lower=args.lower, seed=args.seed,
                     time_limit_s=args.time_limit, params=parse_params(args.param),
                     progress=True, loop_lower=args.loop_lower,
                     lower_time_limit_s=args.lower_time_limit, cache=not args.no_cache)
    schedule.save(args.output)
    return report_plan(scenario, schedule, f"{args.upper} / {args.lower} (seed {args.seed})",
                       args.output)


def cmd_hold(args: argparse.Namespace) -> int:
    """Re-solve the holds of a plan file's routes."""
    from mctp.pipeline.hold import hold
    from mctp.plans.plan_binding import load_plan_for
    from mctp.scenario.definition import load_scenario

    scenario = with_sparse_sizes(load_scenario(args.scenario), args)
    schedule = hold(scenario, load_plan_for(scenario, args.plan, args.force), args.lower,
                    time_limit_s=args.time_limit, progress=True, cache=not args.no_cache)
    schedule.save(args.output)
    return report_plan(scenario, schedule, f"routes of {Path(args.plan).name}, holds by "
                       f"{args.lower}", args.output)
