"""The ``mctp plot`` command (registered by :mod:`mctp.cli`)."""

from __future__ import annotations

import argparse

from mctp.cli.guards import add_force, add_strict
from mctp.figures.plan_map import TASK_LABELS_MAX

#: Figure kinds of ``mctp plot --kind``.
PLOT_KINDS = ("map", "map3d", "state-time", "convergence", "robustness")


def register(sub) -> None:
    """Add the ``plot`` subcommand to the ``mctp`` parser's ``sub``."""
    p = sub.add_parser(
        "plot", help="a figure of a plan: map, map3d, state-time, convergence or robustness",
        description="mctp plot PLAN.json --scenario SCENARIO.toml --kind "
                    "map|map3d|state-time|convergence|robustness -o FIG.png|FIG.svg  "
                    "(convergence takes one or more plans and no scenario; robustness one "
                    "or more plans and the scenario)")
    p.add_argument("plans", nargs="+", metavar="PLAN.json", help="mctp.plan/1 file(s)")
    p.add_argument("--scenario", help="SCENARIO.toml the plan was made for "
                                      "(map, map3d, state-time)")
    p.add_argument("--kind", default="map", help=f"one of {', '.join(PLOT_KINDS)}")
    p.add_argument("--before", action="store_true",
                   help="state-time: also draw the plan without its holds, above")
    p.add_argument("--delays", default="0,1,2,3,4,5,6,8,10",
                   help="robustness: the error bounds D (s), comma-separated")
    p.add_argument("--model", default="shift", help="robustness: shift or legs")
    p.add_argument("--samples", type=int, default=300,
                   help="robustness: Monte Carlo samples per bound")
    p.add_argument("--labels", help="robustness: legend labels, comma-separated, one per "
                                    "plan (default: the buffer each plan was made with)")
    p.add_argument("--title", help="figure title")
    p.add_argument("--task-labels", action=argparse.BooleanOptionalAction, default=None,
                   help="map, map3d: write each task's id beside it (default: on for plans "
                        f"of at most {TASK_LABELS_MAX} tasks)")
    add_strict(p)
    add_force(p)
    p.add_argument("-o", "--output", required=True,
                   help="FIG.png, FIG.svg or FIG.pdf; FIG.html for an interactive map3d "
                        "(needs plotly)")
    p.set_defaults(func=cmd_plot)


def cmd_plot(args: argparse.Namespace) -> int:
    """Draw one figure of the given plan(s) and print where it went."""
    from mctp.errors import InputError, closest_hint
    from mctp.figures.canvas import check_figure_path
    from mctp.plans.plan_file import read_plan_file as load_schedule

    if args.kind not in PLOT_KINDS:
        raise InputError(f"--kind: unknown figure kind '{args.kind}'; choose from: "
                         f"{', '.join(PLOT_KINDS)}" + closest_hint(args.kind, PLOT_KINDS))
    html = args.output.lower().endswith(".html")
    if html and args.kind != "map3d":
        raise InputError(f"-o {args.output}: an HTML page is made for --kind map3d only")
    if not html:
        check_figure_path(args.output)
    if args.kind not in ("convergence", "robustness") and len(args.plans) != 1:
        raise InputError(f"--kind {args.kind}: give one PLAN.json, got {len(args.plans)}")
    if args.before and args.kind != "state-time":
        raise InputError("--before: only with --kind state-time")
    schedules = [load_schedule(p) for p in args.plans]
    if args.kind == "convergence":
        from mctp.figures.convergence import plot_convergence

        labels = [f"{s.upper}/{s.lower} seed {s.seed}" for s in schedules]
        from mctp.plans.schedule import solver_records

        histories = [solver_records(s.stats)[0].get("history") or [] for s in schedules]
        path = plot_convergence(histories, args.output, labels,
                                title=args.title or "convergence of the upper level")
        return _done(path, f"{sum(map(len, histories))} history rows")
    if not args.scenario:
        raise InputError(f"--kind {args.kind}: --scenario SCENARIO.toml is required")
    if args.kind == "robustness":
        return _robustness(args)
    from mctp.plans.plan_binding import check_plan_nodes, load_plan_for
    from mctp.scenario.definition import load_scenario

    scenario = load_scenario(args.scenario)
    schedule = load_plan_for(scenario, args.plans[0], args.force)
    check_plan_nodes(scenario, schedule, args.plans[0], args.scenario)
    if args.kind == "map":
        from mctp.figures.plan_map import plot_plan_map

        return _done(plot_plan_map(scenario, schedule, args.output, args.title,
                                   task_labels=args.task_labels),
                     f"{len(schedule.uavs)} drones")
    if args.kind == "map3d" and html:
        from mctp.figures.plan_html import plan_3d_html

        return _done(plan_3d_html(scenario, schedule, args.output, args.title,
                                  task_labels=args.task_labels),
                     f"{len(schedule.uavs)} drones, interactive")
    if args.kind == "map3d":
        from mctp.figures.plan_3d import plot_plan_3d

        return _done(plot_plan_3d(scenario, schedule, args.output, args.title,
                                  task_labels=args.task_labels),
                     f"{len(schedule.uavs)} drones")
    from mctp.figures.state_time import plot_state_time, schedule_without_holds

    before = schedule_without_holds(schedule) if args.before else None
    return _done(plot_state_time(scenario, schedule, args.output, before=before,
                                 title=args.title), f"{len(schedule.uavs)} drones")


def _robustness(args: argparse.Namespace) -> int:
    """Loss rate against D for each plan (its buffer in the legend)."""
    from mctp.errors import InputError
    from mctp.figures.robustness import plot_robustness
    from mctp.plans.robustness import delay_robustness, load_plan_inputs

    try:
        delays = [float(v) for v in args.delays.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"--delays: expected numbers separated by commas, got "
                         f"'{args.delays}'") from None
    given = None if args.labels is None else [v.strip() for v in args.labels.split(",")]
    if given is not None and len(given) != len(args.plans):
        raise InputError(f"--labels: {len(given)} label(s) for {len(args.plans)} plan(s)")
    curves, labels = [], []
    for plan in args.plans:
        scenario, schedule = load_plan_inputs(args.scenario, plan, args.force)
        rates = [delay_robustness(scenario, schedule, d, model=args.model,
                                  samples=args.samples, seed=0).loss_rate for d in delays]
        curves.append((delays, rates))
        buffer_s = schedule.stats.get("time_buffer_s")
        labels.append(given[len(labels)] if given is not None else
                      f"plan made with a {buffer_s:g} s buffer" if buffer_s is not None
                      else str(plan))
    path = plot_robustness(curves, args.output, labels, args.model, args.title)
    return _done(path, f"{len(curves)} plan(s), {len(delays)} bounds")


def _done(path, what: str) -> int:
    from mctp.cli.guards import console

    console().print(f"figure ({what}) -> {path}")
    return 0
