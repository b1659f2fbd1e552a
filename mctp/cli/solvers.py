"""``mctp solvers`` (the registry's table) and ``mctp bench tsplib``."""

from __future__ import annotations

import argparse

from mctp.cli.output import console, dump_json
from mctp.cli.parser import add_group, parse_params
from mctp.errors import SolverError


def register(sub) -> None:
    """Add ``solvers`` and ``bench`` to the ``mctp`` parser's ``sub``."""
    p = sub.add_parser("solvers", help="the solver backends and whether they can run here")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_solvers)


def register_bench(sub) -> None:
    """Add ``bench tsplib`` to the ``mctp`` parser's ``sub``."""
    from mctp.cli.solve import backend_name
    from mctp.solvers.registry import backend_names

    bench = add_group(sub, "bench", "public benchmark instances")
    p = bench.add_parser("tsplib", help="a TSPLIB instance as the degenerate upper level")
    p.add_argument("file", help="a TSPLIB .tsp file (EUC_2D)")
    p.add_argument("--uavs", type=int, default=1)
    p.add_argument("--objective", choices=("minsum", "minmax"), default="minsum")
    p.add_argument("--distances", choices=("tsplib", "euclidean"), default="tsplib")
    p.add_argument("--upper", default="deap", type=backend_name("upper"),
                   help=f"one of {', '.join(backend_names('upper'))}")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--time-limit", type=float, default=None)
    p.add_argument("--param", action="append", metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_bench_tsplib)


def cmd_solvers(args: argparse.Namespace) -> int:
    """Every registered backend, whether it can run here and why not."""
    from rich.table import Table

    from mctp.solvers.registry import all_backends

    table = Table(title="solver backends")
    for col in ("level", "name", "available", "default limit", "what it is"):
        table.add_column(col)
    rows = []
    for backend in all_backends():
        status = backend.available()
        rows.append({"level": backend.level, "name": backend.name, "available": status.ok,
                     "reason": status.reason, "description": backend.description})
        limit = backend.default_time_limit_s
        table.add_row(backend.level, backend.name,
                      "yes" if status else f"no: {status.reason}",
                      "none" if limit is None else f"{limit:g} s", backend.description)
    if args.json:
        dump_json(rows)
    else:
        console().print(table)
    return 0


def cmd_bench_tsplib(args: argparse.Namespace) -> int:
    """A TSPLIB instance solved as the degenerate upper level."""
    from mctp.models.tsplib import read_tsplib, tsplib_answer, tsplib_problem
    from mctp.solvers.registry import get_upper

    solve_upper = get_upper(args.upper).load()
    instance = read_tsplib(args.file)
    problem = tsplib_problem(instance, args.uavs, args.objective, args.distances)
    result = solve_upper(problem, seed=args.seed, time_limit_s=args.time_limit,
                         params=parse_params(args.param), progress=not args.json)
    if result.plan is None or not result.evaluation.feasible:
        raise SolverError(f"{args.upper} found no feasible plan for {instance.name} "
                         f"({result.status})")
    answer = tsplib_answer(problem, result.plan, args.objective)
    answer.update({"instance": instance.name, "upper": args.upper, "status": result.status,
                   "runtime_s": round(result.runtime_s, 3)})
    if args.json:
        dump_json(answer)
    else:
        console().print(f"{instance.name}, {args.uavs} drone(s), {args.objective}: "
                        f"{answer['objective']:.2f} by {args.upper} in {result.runtime_s:.1f} s")
    return 0
