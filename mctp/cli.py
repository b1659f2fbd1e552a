"""The ``mctp`` command line.

Bad input prints one line on stderr (``mctp: error: ...`` naming the file, field or
entity) and exits with code 2; it never shows a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from mctp.cli_guards import add_force, add_strict, console, input_warnings, quiet_broken_pipe
from mctp.errors import InputError, InputWarning


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"mctp: error: {message} (see '{self.prog} --help')\n")
        raise SystemExit(2)


def _console():
    return console()


def _dump_json(obj: object) -> None:
    sys.stdout.write(json.dumps(obj) + "\n")


# ------------------------------------------------------------------------- commands


def cmd_city_generate(args: argparse.Namespace) -> int:
    from mctp.geometry.city_presets import city_preset

    city = city_preset(args.preset, seed=args.seed)
    city.save(args.output)
    _console().print(f"{args.preset} city: {len(city)} buildings over {city.area_km2:.2f} km2, "
                     f"heights {city.heights_m.min():.1f}-{city.heights_m.max():.1f} m "
                     f"-> {args.output}")
    return 0


def cmd_city_import(args: argparse.Namespace) -> int:
    from mctp.geometry.importers import import_city_with_report
    from mctp.geometry.importers.summary import import_summary

    kwargs = {} if args.default_height is None else {"default_height_m": args.default_height}
    city, report = import_city_with_report(args.file, **kwargs)
    city.save(args.output)
    _console().print(import_summary(city, report, kwargs.get("default_height_m"))
                     + f" -> {args.output}", highlight=False, soft_wrap=True)
    return 0


def cmd_scenario_generate(args: argparse.Namespace) -> int:
    from mctp.scenario import save_scenario
    from mctp.scenario_presets import scenario_preset

    scenario = scenario_preset(args.preset, seed=args.seed)
    path = save_scenario(scenario, args.output)
    _console().print(f"{scenario.name}: {len(scenario.city)} buildings, "
                     f"{len(scenario.tasks)} tasks, {len(scenario.stations)} stations -> {path} "
                     f"(city: {path.parent / scenario.city_file})")
    return 0


def cmd_network_build(args: argparse.Namespace) -> int:
    from mctp.geometry.network import network_for
    from mctp.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    network = network_for(scenario, progress=not args.json)
    if args.output:
        network.save(args.output)
    if args.json:
        _dump_json({"nodes": network.n_nodes, "links": network.n_links,
                    "build_s": round(network.build_s, 3)})
    else:
        _console().print(f"network: {network.n_nodes} nodes, {network.n_links} links, "
                         f"built in {network.build_s:.2f} s"
                         + (f" -> {args.output}" if args.output else ""))
    return 0


def cmd_route(args: argparse.Namespace) -> int:
    from mctp.geometry.kinematics import KinematicLimits
    from mctp.geometry.network import ControlNetwork, network_for
    from mctp.geometry.routing import RouteRefiner, RouteTable, best_route
    from mctp.geometry.trajectory import time_optimal_trajectory
    from mctp.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    ids = scenario.terminal_ids
    for flag, ident in (("--from", args.source), ("--to", args.target)):
        if ident not in ids:
            from mctp.errors import closest_hint

            raise InputError(f"{flag}: unknown terminal '{ident}' in {scenario.source}"
                             + closest_hint(ident, ids))
    network = ControlNetwork.load(args.network) if args.network else network_for(scenario)
    routes = RouteTable.compute(network, alternatives=True)
    k, j = ids.index(args.source), ids.index(args.target)
    import numpy as np

    if not np.isfinite(routes.time_s[k, j]):
        raise InputError(f"no collision-free route from '{args.source}' to '{args.target}'")
    limits = KinematicLimits.from_uav(scenario.uav)

    def is_clear(points):
        return scenario.city.polyline_clear(points, network.margin_m)

    refiner = RouteRefiner.for_city(scenario.city, network.margin_m,
                                    scenario.network.corner_offset_m, limits)
    xyz, route_time = best_route(
        routes, k, j, lambda a, b: scenario.city.segments_clear(a, b, network.margin_m), limits,
        refiner)
    traj = time_optimal_trajectory(xyz, is_clear, limits)
    if args.json:
        _dump_json({"time_s": round(traj.duration_s, 4), "length_m": round(traj.length_m, 4),
                    "route_time_s": round(route_time, 4),
                    "route_xyz_m": np.round(xyz, 3).tolist(), "trajectory": traj.to_json()})
    else:
        _console().print(f"{args.source} -> {args.target}: {traj.duration_s:.2f} s, "
                         f"{traj.length_m:.1f} m flown ({len(xyz)} route points, "
                         f"speed-limit bound of the route {route_time:.2f} s)")
    if args.output:
        traj.save(args.output)
    return 0


def cmd_flight_data(args: argparse.Namespace) -> int:
    from mctp.geometry.flight_data import FlightData
    from mctp.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    data = FlightData.compute(scenario, progress=not args.json)
    summary = _flight_summary(data)
    if args.output:
        import numpy as np

        np.savez_compressed(args.output, terminal_ids=np.array(data.terminal_ids),
                            distance_m=data.distance_m, time_s=data.time_s,
                            route_time_s=data.route_time_s)
    if args.json:
        _dump_json(summary)
    else:
        _console().print_json(json.dumps(summary))
    return 0


def _flight_summary(data) -> dict:
    import numpy as np

    off = ~np.eye(data.n_terminals, dtype=bool)
    return {"terminals": data.n_terminals, "legs": int(off.sum()),
            "time_s": {"min": round(float(data.time_s[off].min()), 2),
                       "mean": round(float(data.time_s[off].mean()), 2),
                       "max": round(float(data.time_s[off].max()), 2)},
            "distance_m": {"min": round(float(data.distance_m[off].min()), 1),
                           "mean": round(float(data.distance_m[off].mean()), 1),
                           "max": round(float(data.distance_m[off].max()), 1)},
            "compute_s": round(data.compute_s, 3)}


def cmd_demo(args: argparse.Namespace) -> int:
    from rich.table import Table

    from mctp.geometry.flight_data import FlightData
    from mctp.geometry.network import network_for
    from mctp.plotting import plot_city_map
    from mctp.scenario import save_scenario
    from mctp.scenario_presets import paper_virtual

    console = _console()
    out = Path(args.output)
    t0 = time.perf_counter()
    scenario = paper_virtual(seed=args.seed)
    path = save_scenario(scenario, out / "scenario.toml")
    console.print(f"[bold]{scenario.name}[/]: {len(scenario.city)} buildings, "
                  f"{len(scenario.tasks)} tasks, {len(scenario.stations)} stations (p-median) "
                  f"-> {path}")
    network = network_for(scenario, progress=True)
    network.save(out / "network.npz")
    data = FlightData.compute(scenario, network, progress=True)
    summary = _flight_summary(data)
    table = Table(title="paper-virtual geometry")
    table.add_column("quantity")
    table.add_column("value", justify="right")
    table.add_row("control points (nodes)", f"{network.n_nodes:,}")
    table.add_row("links (directed)", f"{network.n_links:,}")
    table.add_row("network build", f"{network.build_s:.2f} s")
    table.add_row("legs (trajectories)", f"{summary['legs']:,}")
    table.add_row("leg time min / mean / max",
                  "{min} / {mean} / {max} s".format(**summary["time_s"]))
    table.add_row("leg distance min / mean / max",
                  "{min} / {mean} / {max} m".format(**summary["distance_m"]))
    table.add_row("flight data", f"{data.compute_s:.2f} s")
    console.print(table)
    example = [data.leg(0, len(scenario.stations) + k).xyz_m for k in range(3)]
    fig = plot_city_map(scenario.city, out / "city.png", scenario.stations, scenario.tasks,
                        example, title="paper-virtual: tasks, stations and three legs")
    console.print(f"figure -> {fig}")
    from mctp.bilevel import solve

    schedule = solve(scenario, upper="deap", lower="highs", seed=args.seed, flight_data=data)
    plan_path = schedule.save(out / "plan.json")
    o, c = schedule.objective, schedule.conflicts
    console.print(f"deap (200 x 200) + highs: {o['f1_uavs']} drones, "
                  f"{o['f2_distance_m']:.0f} m flown, makespan {o['f3_makespan_s']:.1f} s, "
                  f"{c['before']} conflict(s) before holding, {c['after']} after, "
                  f"{o['f4_hold_s']:.1f} s of holding, F = {o['F']:.4f} -> {plan_path}")
    from mctp.figures.plan_3d import plot_plan_3d
    from mctp.figures.plan_map import plot_plan_map
    from mctp.figures.state_time import plot_state_time, schedule_without_holds

    figures = [plot_plan_map(scenario, schedule, out / "plan.png"),
               plot_plan_3d(scenario, schedule, out / "plan_3d.png"),
               plot_state_time(scenario, schedule, out / "state_time.png",
                               before=schedule_without_holds(schedule))]
    console.print(f"figures -> {', '.join(str(f) for f in figures)}")
    console.print(f"check it: mctp validate {path} {plan_path}; total "
                  f"{time.perf_counter() - t0:.1f} s")
    return 0


def _params(pairs: list[str] | None) -> dict:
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


def cmd_solve(args: argparse.Namespace) -> int:
    from mctp.bilevel import solve
    from mctp.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    schedule = solve(scenario, upper=args.upper, lower=args.lower, seed=args.seed,
                     time_limit_s=args.time_limit, params=_params(args.param),
                     progress=True, loop_lower=args.loop_lower,
                     lower_time_limit_s=args.lower_time_limit)
    schedule.save(args.output)
    return _report_plan(scenario, schedule, f"{args.upper} / {args.lower} (seed {args.seed})",
                        args.output)


def cmd_hold(args: argparse.Namespace) -> int:
    from mctp.bilevel import hold
    from mctp.models.plan_binding import load_plan_for
    from mctp.scenario import load_scenario

    scenario = load_scenario(args.scenario)
    schedule = hold(scenario, load_plan_for(scenario, args.plan, args.force), args.lower,
                    time_limit_s=args.time_limit, progress=True)
    schedule.save(args.output)
    return _report_plan(scenario, schedule, f"routes of {Path(args.plan).name}, holds by "
                        f"{args.lower}", args.output)


def _report_plan(scenario, schedule, title: str, output) -> int:
    """Print the per-drone table (paper Table 4), conflicts and scores; the exit code."""
    from rich.table import Table

    from mctp.figures.tables import uav_rows

    console = _console()
    table = Table(title=f"{scenario.name}: {title}")
    rows = uav_rows(schedule)
    for col in rows[0] if rows else ():
        table.add_column(col, justify="left" if col in ("UAV", "sequence") else "right")
    for row in rows:
        table.add_row(*(f"{v:.1f}" if isinstance(v, float) else str(v) for v in row.values()))
    console.print(table)
    o, c, st = schedule.objective, schedule.conflicts, schedule.stats
    grid = (f" (the {scenario.conflicts.dt_s:g} s grid sees {c['grid_before']} before, "
            f"{c['grid_after']} after)" if "grid_before" in c else "")
    console.print(f"conflicts before holding: {c['before']}, after: {c['after']}{grid}")
    if "lower_status" in st:
        gap = "" if st.get("lower_gap") is None else f", gap {st['lower_gap']:.2%}"
        console.print(f"lower level: {st['lower_status']} in {st['lower_runtime_s']:.2f} s "
                      f"({st['disjunctions']} disjunctions{gap})")
    console.print(f"F = {o['F']:.4f}: f1 {o['f1_uavs']} drones, f2 {o['f2_distance_m']:.1f} m, "
                  f"f3 {o['f3_makespan_s']:.1f} s makespan, f4 {o['f4_hold_s']:.1f} s holding; "
                  f"status {st['status']}"
                  + (f", upper level {st['upper_runtime_s']:.2f} s" if "upper_runtime_s" in st
                     else "") + f" -> {output}")
    if not st["feasible"]:
        console.print("[red]infeasible:[/] " + "; ".join(st["violations"]))
        return 1
    return 0


def cmd_solvers(args: argparse.Namespace) -> int:
    from rich.table import Table

    from mctp.solvers.registry import all_backends

    table = Table(title="solver backends")
    for col in ("level", "name", "available", "what it is"):
        table.add_column(col)
    rows = []
    for backend in all_backends():
        status = backend.available()
        rows.append({"level": backend.level, "name": backend.name, "available": status.ok,
                     "reason": status.reason, "description": backend.description})
        table.add_row(backend.level, backend.name,
                      "yes" if status else f"no: {status.reason}", backend.description)
    if args.json:
        _dump_json(rows)
    else:
        _console().print(table)
    return 0


def cmd_bench_tsplib(args: argparse.Namespace) -> int:
    from mctp.models.tsplib import read_tsplib, tsplib_answer, tsplib_problem
    from mctp.solvers.registry import get_upper

    solve_upper = get_upper(args.upper).load()
    instance = read_tsplib(args.file)
    problem = tsplib_problem(instance, args.uavs, args.objective, args.distances)
    result = solve_upper(problem, seed=args.seed, time_limit_s=args.time_limit,
                         params=_params(args.param), progress=not args.json)
    if result.plan is None or not result.evaluation.feasible:
        raise InputError(f"{args.upper} found no feasible plan for {instance.name} "
                         f"({result.status})")
    answer = tsplib_answer(problem, result.plan, args.objective)
    answer.update({"instance": instance.name, "upper": args.upper, "status": result.status,
                   "runtime_s": round(result.runtime_s, 3)})
    if args.json:
        _dump_json(answer)
    else:
        _console().print(f"{instance.name}, {args.uavs} drone(s), {args.objective}: "
                         f"{answer['objective']:.2f} by {args.upper} in {result.runtime_s:.1f} s")
    return 0


def cmd_conflicts(args: argparse.Namespace) -> int:
    from mctp.geometry.conflicts import conflict_report, forbidden_offsets
    from mctp.geometry.trajectory import Trajectory
    from mctp.scenario import ConflictRules

    if args.first == "pair":
        if args.separation is None:
            raise InputError("conflicts pair: --separation R is required")
        a, b = Trajectory.load(args.second), Trajectory.load(args.third)
        rules = ConflictRules(separation_m=args.separation)
        intervals = forbidden_offsets(a, b, rules)
        if args.json:
            _dump_json({"forbidden_offsets_s": [[round(float(lo), 6), round(float(hi), 6)]
                                                for lo, hi in intervals]})
        else:
            _console().print(f"{len(intervals)} forbidden interval(s) of B's departure minus "
                             f"A's: " + ", ".join(f"[{lo:.3f}, {hi:.3f}]" for lo, hi in intervals))
        return 0
    if args.third is not None:
        raise InputError("conflicts: give SCENARIO.toml PLAN.json, or pair A.json B.json")
    from mctp.models.plan_binding import load_plan_for
    from mctp.models.schedule import timelines
    from mctp.scenario import load_scenario

    scenario = load_scenario(args.first)
    report = conflict_report(timelines(load_plan_for(scenario, args.second, args.force)),
                             scenario.conflicts)
    if args.json:
        _dump_json(report.to_json())
    else:
        for c in report.to_json()["conflicts"]:
            _console().print(c)
        _console().print(f"{report.count} conflict(s)")
    return 0


def cmd_validate(args: argparse.Namespace) -> int:
    from mctp.models.plan_binding import load_plan_for
    from mctp.scenario import load_scenario
    from mctp.validate import validate

    scenario = load_scenario(args.scenario)
    report = validate(scenario, load_plan_for(scenario, args.plan, args.force), dt_s=args.dt)
    if args.json:
        _dump_json(report.to_json())
    elif report.valid:
        _console().print(f"valid: {Path(args.plan).name} passes every check "
                         f"({report.checked['uavs']} drones, separation sampled every "
                         f"{args.dt:g} s)")
    else:
        for v in report.violations:
            sys.stdout.write(f"{v.rule}: {v.message}\n")
        sys.stdout.write(f"{len(report.violations)} violation(s)\n")
    return 0 if report.valid else 1


# ------------------------------------------------------------------------- parser


def build_parser() -> argparse.ArgumentParser:
    """The ``mctp`` argument parser with all its subcommands."""
    parser = _Parser(prog="mctp", description="Multi-UAV cooperative trajectory planning.")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser("demo", help="the main job on the built-in paper-virtual scenario")
    p.add_argument("-o", "--output", default="out/demo", help="output folder")
    p.add_argument("--seed", type=int, default=7)
    p.set_defaults(func=cmd_demo)

    city = sub.add_parser("city", help="generate or import a city").add_subparsers(
        dest="city_command", required=True, parser_class=_Parser)
    p = city.add_parser("generate", help="a seeded preset city")
    p.add_argument("--preset", choices=("virtual", "real-scale"), default="virtual")
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("-o", "--output", required=True, help="CITY.geojson")
    p.set_defaults(func=cmd_city_generate)
    p = city.add_parser("import", help="import .osm.pbf, .geojson or .obj/.stl/.glb")
    p.add_argument("file")
    p.add_argument("-o", "--output", required=True, help="CITY.geojson")
    p.add_argument("--default-height", type=float, default=None,
                   help="height (m) of buildings without height data")
    p.set_defaults(func=cmd_city_import)

    scen = sub.add_parser("scenario", help="generate scenarios").add_subparsers(
        dest="scenario_command", required=True, parser_class=_Parser)
    p = scen.add_parser("generate", help="a built-in scenario (writes its city beside it)")
    p.add_argument("--preset", choices=("paper-virtual", "real-scale"), default="paper-virtual")
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("-o", "--output", required=True, help="SCENARIO.toml")
    p.set_defaults(func=cmd_scenario_generate)

    net = sub.add_parser("network", help="the control network").add_subparsers(
        dest="network_command", required=True, parser_class=_Parser)
    p = net.add_parser("build", help="build a scenario's control network")
    p.add_argument("scenario")
    p.add_argument("-o", "--output", help="NET.npz")
    p.add_argument("--json", action="store_true", help='print {"nodes", "links", "build_s"}')
    add_strict(p)
    p.set_defaults(func=cmd_network_build)

    p = sub.add_parser("route", help="the shortest-time route and trajectory between terminals")
    p.add_argument("scenario")
    p.add_argument("--from", dest="source", required=True, help="terminal id")
    p.add_argument("--to", dest="target", required=True, help="terminal id")
    p.add_argument("--network", help="a NET.npz built for this scenario (else built now)")
    p.add_argument("-o", "--output", help="write the trajectory JSON here")
    p.add_argument("--json", action="store_true")
    add_strict(p)
    p.set_defaults(func=cmd_route)

    p = sub.add_parser("flight-data", help="distance and time matrices of a scenario")
    p.add_argument("scenario")
    p.add_argument("-o", "--output", help="write the matrices as .npz")
    p.add_argument("--json", action="store_true")
    add_strict(p)
    p.set_defaults(func=cmd_flight_data)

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
    add_strict(p)
    p.set_defaults(func=cmd_solve)

    p = sub.add_parser("hold", help="re-solve the holding times of a plan's routes")
    p.add_argument("scenario")
    p.add_argument("plan", help="PLAN.json (its holds are discarded)")
    p.add_argument("--lower", required=True, help="highs, cbc, cpsat or greedy")
    p.add_argument("--time-limit", type=float, default=None, help="seconds (default 60)")
    p.add_argument("-o", "--output", required=True, help="PLAN2.json")
    add_strict(p)
    add_force(p)
    p.set_defaults(func=cmd_hold)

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

    p = sub.add_parser("solvers", help="the solver backends and whether they can run here")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_solvers)

    from mctp.experiments.commands import register as register_experiment
    from mctp.figures.commands import register as register_plot

    register_experiment(sub)
    register_plot(sub)

    bench = sub.add_parser("bench", help="public benchmark instances").add_subparsers(
        dest="bench_command", required=True, parser_class=_Parser)
    p = bench.add_parser("tsplib", help="a TSPLIB instance as the degenerate upper level")
    p.add_argument("file", help="a TSPLIB .tsp file (EUC_2D)")
    p.add_argument("--uavs", type=int, default=1)
    p.add_argument("--objective", choices=("minsum", "minmax"), default="minsum")
    p.add_argument("--distances", choices=("tsplib", "euclidean"), default="tsplib")
    p.add_argument("--upper", default="deap")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--time-limit", type=float, default=None)
    p.add_argument("--param", action="append", metavar="KEY=VALUE")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_bench_tsplib)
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
    except BrokenPipeError:
        return quiet_broken_pipe()
    except InputWarning as exc:  # raised by --strict
        sys.stderr.write(f"mctp: error: {exc} (--strict)\n")
        return 2
    except InputError as exc:
        sys.stderr.write(f"mctp: error: {exc}\n")
        return 2
    except OSError as exc:
        where = f"{exc.filename}: " if getattr(exc, "filename", None) else ""
        sys.stderr.write(f"mctp: error: {where}{exc.strerror or exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("mctp: interrupted\n")
        return 130


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
