"""Lower-level figures: time to a proven optimum of the holding-time assignment, per backend.

Prints one JSON document (a short summary goes to stderr)::

    .venv/bin/python benchmarks/lower.py [--quick] [--skip-scale] [--skip-solve]

Three parts:

1. ``paper_virtual``: the lower-level problems of GA plans of paper-virtual (seed 7),
   q1 = 0.05 and q1 = 0.5, at the scenario's 20 m separation and (harder, more
   conflicts) at 40 m. Per plan: disjunctions, conflicts at zero hold (disjunctions that
   zero holds break), the time to build the problem, and per backend (highs, cbc, cpsat,
   greedy) the time, status and total hold; greedy's total against the optimum.
   Target: every exact backend proves optimality within 2 s.
2. ``scale``: 100 drones, 1,000 tasks (``real_scale(seed=7, n_tasks=1000,
   n_stations=100)``). ``FlightData.lazy`` refines all 1.1 million routes before it
   returns (about 20 min here), so by default the flight data is the route table with
   routes refined and legs built on demand, as ``benchmarks/conflicts.py`` does
   (``--lazy-all``: ``FlightData.lazy``). The 100-drone plan is a nearest-neighbour
   split (the drones take turns to add the task nearest in flight time) decoded by the
   GA's decoder (recharge stops, end stations), with the real durations of its legs
   written into the time matrix; ``--scale-ga S`` also times a short GA run (population
   20, generations 20, within S seconds) on it. Then the holding problem's build time
   and each backend with ``time_limit_s = 60``: time, status, objective, bound, gap.
   Target: deconflicted within 60 s.
3. ``whole_solve``: :func:`mctp.pipeline.bilevel.solve` with the lower level in the GA's loop:
   paper-virtual at the paper's GA settings (200 x 200; target <= 60 s) and the
   real-city setting (``real_scale(seed=7)``, 20 tasks, 500 x 500; target <= 30 s,
   the paper: 453 s), lower ``highs``.

4. ``dense``: the dense random case: paper-virtual at 60 m separation, 10 drones with 4
   random tasks each (``random.Random(12)``, 598 disjunctions), each exact backend through
   the registry (by parts, row generation; ``--dense-time-limit``, 120 s, so that a
   proof beyond the 30 s target still shows on a loaded machine). Target: ``highs``
   proves it <= 30 s.
5. ``busy``: busy-virtual (200 tasks, 50 m, 10 s buffer): the holding problems of GA
   plans (``--busy-plans``: plan files to take the routes from, else GA 100 x 60 runs),
   per exact backend time, status and total hold; the backends must agree; the ratio of
   highs's time to cpsat's. Targets: highs proves each <= 10 s and within 2x of cpsat.

``--quick`` takes fewer plans and skips part 2; ``--skip-scale`` skips part 2;
``--only dense,busy`` runs only the named parts (virtual, scale, solve, dense, busy).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from collections import Counter

import numpy as np

BACKENDS = ("highs", "cbc", "cpsat", "greedy")
EXACT = ("highs", "cbc", "cpsat")


def _log(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _round(value, digits: int = 4):
    return None if value is None else round(float(value), digits)


def _with_q1(scenario, q1: float):
    return dataclasses.replace(scenario, objective=dataclasses.replace(scenario.objective,
                                                                       q1=q1))


def _solve_all(holding, time_limit_s: float, backends=BACKENDS) -> dict:
    """Each backend on ``holding``: time, status, objective, bound, gap, feasible."""
    from mctp.models.lower import check_holds
    from mctp.solvers.registry import get_lower

    out = {}
    for name in backends:
        solve = get_lower(name).load()
        start = time.perf_counter()
        result = solve(holding, time_limit_s=time_limit_s)
        wall = time.perf_counter() - start
        ok = result.holds_s is not None and check_holds(holding, np.array(result.holds_s),
                                                        tol=1e-5)[0]
        out[name] = {"wall_s": round(wall, 3), "runtime_s": round(result.runtime_s, 3),
                     "status": result.status, "objective": _round(result.objective),
                     "bound": _round(result.bound), "gap": _round(result.gap, 6),
                     "conflict_free": bool(ok)}
    return out


def _warm_up() -> None:
    """Import every backend and solve a one-row problem, so that timings leave out
    imports and compilation."""
    from mctp.models.lower import HoldingProblem

    tiny = HoldingProblem(uav_ids=("a", "b"), hold_owner=np.array([[0, -1], [1, -1]]),
                          event_const=np.array([0.0, 0.0, 0.0]),
                          event_first=np.array([0, 0, 1]), event_last=np.array([0, 1, 2]),
                          disjunctions=np.array([[2, 1, 1, 2]]),
                          bounds=np.array([[-1.0, -1.0]]), kinds=("leg-leg",), labels=("",),
                          hold_cap_s=10.0, horizon_s=10.0)
    _solve_all(tiny, 10.0)


def _describe(holding, build_s: float) -> dict:
    from mctp.models.lower import check_holds

    _, broken = check_holds(holding, np.zeros(holding.n_holds))
    return {"drones": holding.n_uavs, "holds": holding.n_holds,
            "disjunctions": holding.n_disjunctions,
            "kinds": dict(Counter(holding.kinds)),
            "conflicts_at_zero_hold": len(broken),
            "conflict_kinds_at_zero_hold": dict(Counter(holding.kinds[k] for k in broken)),
            "build_s": round(build_s, 3)}


def paper_virtual_part(quick: bool) -> dict:
    """Part 1: GA plans of paper-virtual, at 20 m and 40 m separation."""
    from mctp.geometry.conflicts.offsets import ForbiddenOffsetCache
    from mctp.models.lower import build_holding_problem
    from mctp.models.upper import AllocationProblem
    from mctp.pipeline.geometry import flight_data_for, network_for
    from mctp.scenario.presets import paper_virtual
    from mctp.solvers.registry import get_upper

    solve_deap = get_upper("deap").solve

    scenario = paper_virtual(seed=7)
    flight_data = flight_data_for(scenario, network_for(scenario))
    xyz = np.array([t.xyz for t in scenario.terminals])
    cache = ForbiddenOffsetCache(lambda key: flight_data.leg(*key))
    seeds = range(1, 3) if quick else range(1, 6)
    ga = {"population": 100, "generations": 80}
    separations = (scenario.conflicts.separation_m, 40.0)
    cases = []
    for q1 in (0.05, 0.5):
        problem = AllocationProblem.from_flight_data(_with_q1(scenario, q1), flight_data)
        seen = set()
        for seed in seeds:
            plan = solve_deap(problem, seed=seed, params=ga).plan
            if plan in seen:
                continue
            seen.add(plan)
            for separation in separations:
                rules = dataclasses.replace(scenario.conflicts, separation_m=separation)
                start = time.perf_counter()
                holding = build_holding_problem(problem, plan, cache, xyz, rules)
                build_s = time.perf_counter() - start
                case = {"q1": q1, "ga_seed": seed, "separation_m": separation,
                        **_describe(holding, build_s),
                        "backends": _solve_all(holding, 60.0)}
                best = case["backends"]["highs"]["objective"]
                greedy = case["backends"]["greedy"]["objective"]
                if best is not None and greedy is not None:
                    case["greedy_over_optimum_s"] = round(greedy - best, 4)
                cases.append(case)
                _log(f"paper-virtual q1={q1} seed={seed} sep={separation:g}: "
                     f"{holding.n_disjunctions} disjunctions, "
                     f"{case['conflicts_at_zero_hold']} conflicts; " + ", ".join(
                         f"{k} {v['wall_s']:.2f}s {v['status']} {v['objective']}"
                         for k, v in case["backends"].items()))
    summary = {}
    for name in BACKENDS:
        walls = [c["backends"][name]["wall_s"] for c in cases]
        summary[name] = {"max_wall_s": max(walls), "median_wall_s": float(np.median(walls)),
                         "all_optimal": all(c["backends"][name]["status"] == "optimal"
                                            for c in cases),
                         "all_conflict_free": all(c["backends"][name]["conflict_free"]
                                                  for c in cases)}
    summary["exact_agree"] = all(
        max(c["backends"][n]["objective"] for n in EXACT)
        - min(c["backends"][n]["objective"] for n in EXACT) <= 2e-3 * max(c["holds"], 1)
        for c in cases)
    summary["target_s"] = 2.0
    summary["target_met"] = all(summary[n]["max_wall_s"] <= 2.0 and summary[n]["all_optimal"]
                                for n in EXACT)
    return {"plans": len(cases) // len(separations), "ga_params": ga, "cases": cases,
            "summary": summary}


def nearest_neighbour_chromosome(time_s: np.ndarray, m: int) -> tuple[np.ndarray, np.ndarray]:
    """Order and allocation layers: drones take turns to add their nearest task (time)."""
    n = time_s.shape[0] - m
    last = list(range(m))
    left = np.ones(m + n, dtype=bool)
    left[:m] = False
    routes: list[list[int]] = [[] for _ in range(m)]
    while left.any():
        for d in range(m):
            if not left.any():
                break
            row = np.where(left, time_s[last[d]], np.inf)
            nearest = int(np.argmin(row))
            routes[d].append(nearest - m)
            last[d] = nearest
            left[nearest] = False
    order = np.array([t for route in routes for t in route], dtype=np.int64)
    alloc = np.array([d for d, route in enumerate(routes) for _ in route], dtype=np.int64)
    return order, alloc


def _on_demand_flight_data(scenario, network):
    """Flight data whose legs are routed and built when first asked for.

    The matrices start as the network's shortest route times (Dijkstra, no refinement);
    :func:`_settle_plan` writes the real durations of the legs a plan uses into them.
    ``FlightData.lazy`` refines all 1.1 million routes first (20 min here), which is
    what this avoids.
    """
    from mctp.geometry.flight.kinematics import KinematicLimits
    from mctp.geometry.legs.flight_data import FlightData
    from mctp.geometry.routes.routing import RouteRefiner, RouteTable

    routes = RouteTable.compute(network)
    route_time = np.array(routes.terminal_time_s)
    xyz = np.array([t.xyz for t in scenario.terminals])
    straight = np.linalg.norm(xyz[:, None, :] - xyz[None, :, :], axis=2)
    limits = KinematicLimits.from_uav(scenario.uav)
    refiner = RouteRefiner.for_city(scenario.city, network.margin_m,
                                    scenario.network.corner_offset_m, limits)
    return FlightData(scenario.terminal_ids, straight, route_time.copy(), route_time, routes,
                      scenario.city, limits, refiner=refiner)


def _settle_plan(scenario, flight_data, order, alloc, min_uavs: int, rounds: int = 4):
    """Decode ``order, alloc``, then write the real durations of the plan's legs into the
    time matrix and decode again (recharge stops and end stations depend on them), a few
    rounds; the last plan is kept with a matrix that holds its legs' real durations."""
    from mctp.models.upper import AllocationProblem
    from mctp.solvers.upper import deap_ga

    times = np.array(flight_data.time_s)
    lengths = np.array(flight_data.distance_m)

    def problem_now():
        fd = dataclasses.replace(flight_data, time_s=times.copy(), distance_m=lengths.copy())
        return AllocationProblem.from_flight_data(scenario, fd, min_uavs=min_uavs)

    def settle(plan) -> bool:
        changed = False
        for route in plan.routes:
            nodes = [route.start, *route.stops, route.end]
            for k, j in zip(nodes[:-1], nodes[1:], strict=True):
                leg = flight_data.leg(k, j)
                if times[k, j] != leg.duration_s:
                    times[k, j], lengths[k, j] = leg.duration_s, leg.length_m
                    changed = True
        return changed

    done = 0
    while True:
        done += 1
        plan = deap_ga.DecoderData(problem_now()).plan(order, alloc)
        if not settle(plan) or done == rounds:
            break
    return problem_now(), plan, done


def scale_inputs(lazy_all: bool = False) -> dict:
    """The 100-drone, 1,000-task case: scenario, flight data, plan, its legs."""
    from mctp.models.upper import evaluate
    from mctp.pipeline.geometry import lazy_flight_data_for, network_for
    from mctp.scenario.presets import real_scale

    setup: dict = {}
    start = time.perf_counter()
    scenario = real_scale(seed=7, n_tasks=1000, n_stations=100)
    setup["scenario_s"] = round(time.perf_counter() - start, 2)
    start = time.perf_counter()
    network = network_for(scenario)
    setup["network_s"] = round(time.perf_counter() - start, 2)
    start = time.perf_counter()
    if lazy_all:
        flight_data = lazy_flight_data_for(scenario, network)
        setup["flight_data"] = "FlightData.lazy (every route refined now, legs on demand)"
    else:
        flight_data = _on_demand_flight_data(scenario, network)
        setup["flight_data"] = ("route table (Dijkstra from every terminal), routes refined "
                                "and legs built on demand")
    setup["flight_data_s"] = round(time.perf_counter() - start, 2)
    _log(f"scale: setup {setup}")
    m = len(scenario.stations)
    start = time.perf_counter()
    order, alloc = nearest_neighbour_chromosome(np.array(flight_data.time_s), m)
    problem, plan, rounds = _settle_plan(scenario, flight_data, order, alloc, m)
    evaluation = evaluate(problem, plan)
    legs = {}
    for route in plan.routes:
        nodes = [route.start, *route.stops, route.end]
        for key in zip(nodes[:-1], nodes[1:], strict=True):
            legs[key] = flight_data.leg(*key)
    plan_info = {
        "how": "nearest-neighbour split (the drones take turns to add the task nearest in "
               "flight time) decoded by the GA's decoder (recharge stops, end stations); "
               "the legs it uses routed and built",
        "seconds": round(time.perf_counter() - start, 2), "decode_rounds": rounds,
        "drones": len(plan.routes),
        "legs": len(legs), "recharge_stops": sum(s < m for r in plan.routes for s in r.stops),
        "feasible": evaluation.feasible, "F": _round(evaluation.F),
        "makespan_s": _round(evaluation.f3_makespan_s, 1)}
    _log(f"scale: plan {plan_info}")
    return {"scenario": scenario, "flight_data": flight_data, "problem": problem,
            "plan": plan, "legs": legs, "xyz": np.array([t.xyz for t in scenario.terminals]),
            "rules": scenario.conflicts, "setup": setup, "plan_info": plan_info}


def scale_ga(problem, seconds: float) -> dict:
    """A short GA run on the 1,000-task problem: how far it gets in ``seconds``."""
    from mctp.solvers.registry import get_upper

    params = {"population": 20, "generations": 20, "memetic": 1, "ils_iterations": 0}
    start = time.perf_counter()
    ga = get_upper("deap").solve(problem, seed=1, time_limit_s=seconds, params=params)
    return {"params": {**params, "time_limit_s": seconds},
            "seconds": round(time.perf_counter() - start, 2), "status": ga.status,
            "generations_done": ga.iterations, "F": _round(ga.objective),
            "drones": len(ga.plan.routes) if ga.plan else None}


def scale_part(time_limit_s: float, ga_seconds: float, lazy_all: bool) -> dict:
    """Part 2: 100 drones, 1,000 tasks."""
    from mctp.geometry.conflicts.offsets import ForbiddenOffsetCache
    from mctp.models.lower import build_holding_problem

    inputs = scale_inputs(lazy_all)
    out: dict = {"tasks": len(inputs["scenario"].tasks),
                 "stations": len(inputs["scenario"].stations), "setup": inputs["setup"],
                 "plan": inputs["plan_info"]}
    if ga_seconds > 0:
        out["ga"] = scale_ga(inputs["problem"], ga_seconds)
        _log(f"scale: GA {out['ga']}")
    legs = inputs["legs"]
    cache = ForbiddenOffsetCache(lambda key: legs[key])
    start = time.perf_counter()
    holding = build_holding_problem(inputs["problem"], inputs["plan"], cache, inputs["xyz"],
                                    inputs["rules"])
    out["holding"] = _describe(holding, time.perf_counter() - start)
    _log(f"scale: holding {out['holding']}")
    out["backends"] = {}
    for name in BACKENDS:
        out["backends"].update(_solve_all(holding, time_limit_s, (name,)))
        _log(f"scale: {name} {out['backends'][name]}")
    out["target_s"] = time_limit_s
    return out


def whole_solve_part(quick: bool) -> dict:
    """Part 3: the bilevel solve, lower level in the GA's loop."""
    from mctp.pipeline.bilevel import solve
    from mctp.pipeline.geometry import flight_data_for, network_for
    from mctp.scenario.presets import paper_virtual, real_scale

    cases = []
    settings = [("paper-virtual", paper_virtual(seed=7), None, 60.0),
                ("real-scale-20", real_scale(seed=7), {"population": 500,
                                                       "generations": 500}, 30.0)]
    for name, scenario, params, target in settings:
        start = time.perf_counter()
        flight_data = flight_data_for(scenario, network_for(scenario))
        geometry_s = time.perf_counter() - start
        start = time.perf_counter()
        schedule = solve(scenario, upper="deap", lower="highs", seed=1, flight_data=flight_data,
                         params=params)
        total = time.perf_counter() - start
        stats = {k: v for k, v in schedule.stats.items() if k != "history"}
        case = {"case": name, "params": params or "defaults (200 x 200)",
                "geometry_s": round(geometry_s, 2), "solve_s": round(total, 2),
                "target_s": target, "target_met": total <= target,
                "objective": schedule.objective, "conflicts": schedule.conflicts,
                "stats": stats}
        cases.append(case)
        _log(f"whole solve {name}: {total:.1f} s (target {target:g}), stats "
             f"loop_plans={stats.get('loop_plans')} loop_solves={stats.get('loop_solves')} "
             f"loop_s={stats.get('loop_s')} conflicts={schedule.conflicts}")
    return {"cases": cases}


def dense_part(time_limit_s: float, seed: int = 12) -> dict:
    """Part 4: the dense random case (10 drones x 4 tasks at 60 m on paper-virtual)."""
    import random

    from mctp.geometry.conflicts.offsets import ForbiddenOffsetCache
    from mctp.models.lower import build_holding_problem
    from mctp.models.upper import AllocationPlan, AllocationProblem, UavRoute
    from mctp.pipeline.geometry import flight_data_for, network_for
    from mctp.scenario.presets import paper_virtual

    scenario = paper_virtual(seed=7)
    scenario = dataclasses.replace(scenario, conflicts=dataclasses.replace(
        scenario.conflicts, separation_m=60.0))
    flight_data = flight_data_for(scenario, network_for(scenario))
    problem = AllocationProblem.from_flight_data(scenario, flight_data)
    xyz = np.array([t.xyz for t in scenario.terminals])
    cache = ForbiddenOffsetCache(lambda key: flight_data.leg(*key))
    rng = random.Random(seed)
    m, n = problem.n_stations, problem.n_tasks
    starts = rng.sample(range(m), 10)
    ends = rng.sample(starts, 10)
    tasks = rng.sample(range(n), 40)
    plan = AllocationPlan(tuple(UavRoute(starts[d], tuple(m + t for t in tasks[4 * d:4 * d + 4]),
                                         ends[d]) for d in range(10)))
    start = time.perf_counter()
    holding = build_holding_problem(problem, plan, cache, xyz, scenario.conflicts)
    case = {"seed": seed, **_describe(holding, time.perf_counter() - start),
            "backends": _solve_all(holding, time_limit_s, EXACT)}
    highs = case["backends"]["highs"]
    case["target_s"] = 30.0
    case["target_met"] = highs["status"] == "optimal" and highs["wall_s"] <= 30.0
    _log(f"dense: {holding.n_disjunctions} disjunctions; " + ", ".join(
        f"{k} {v['wall_s']:.1f}s {v['status']} {v['objective']} (bound {v['bound']})"
        for k, v in case["backends"].items()))
    return case


def busy_part(plan_files: list[str], time_limit_s: float) -> dict:
    """Part 5: holding problems of busy-virtual plans, exact backends compared."""
    from mctp.geometry.conflicts.offsets import ForbiddenOffsetCache
    from mctp.models.lower import build_holding_problem
    from mctp.models.upper import AllocationProblem
    from mctp.pipeline.geometry import flight_data_for, network_for
    from mctp.plans.plan_file import read_plan_file as load_schedule
    from mctp.plans.schedule import allocation_plan
    from mctp.scenario.presets import busy_virtual
    from mctp.solvers.registry import get_upper

    solve_deap = get_upper("deap").solve
    scenario = busy_virtual(seed=7)
    start = time.perf_counter()
    flight_data = flight_data_for(scenario, network_for(scenario))
    geometry_s = time.perf_counter() - start
    problem = AllocationProblem.from_flight_data(scenario, flight_data)
    xyz = np.array([t.xyz for t in scenario.terminals])
    cache = ForbiddenOffsetCache(lambda key: flight_data.leg(*key))
    plans = [(f, allocation_plan(load_schedule(f), problem)) for f in plan_files]
    if not plans:
        plans = [(f"ga seed {seed}", solve_deap(problem, seed=seed, params={
            "population": 100, "generations": 60}).plan) for seed in (1, 2)]
    cases = []
    for name, plan in plans:
        start = time.perf_counter()
        holding = build_holding_problem(problem, plan, cache, xyz, scenario.conflicts)
        case = {"plan": str(name), **_describe(holding, time.perf_counter() - start),
                "backends": _solve_all(holding, time_limit_s, EXACT)}
        b = case["backends"]
        values = [b[k]["objective"] for k in EXACT if b[k]["objective"] is not None]
        case["exact_agree"] = len(values) == 3 and max(values) - min(values) <= 2e-3 * max(
            holding.n_holds, 1) and all(b[k]["status"] == "optimal" for k in EXACT)
        case["highs_over_cpsat"] = round(b["highs"]["wall_s"] / max(b["cpsat"]["wall_s"],
                                                                     1e-3), 2)
        case["target_met"] = (b["highs"]["status"] == "optimal" and b["highs"]["wall_s"] <= 10
                              and case["highs_over_cpsat"] <= 2.0)
        cases.append(case)
        _log(f"busy {name}: {holding.n_disjunctions} disjunctions, "
             f"{case['conflicts_at_zero_hold']} conflicts at zero hold; " + ", ".join(
                 f"{k} {v['wall_s']:.2f}s {v['status']} {v['objective']}" for k, v in b.items())
             + f"; highs/cpsat {case['highs_over_cpsat']}")
    return {"geometry_s": round(geometry_s, 1), "cases": cases}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true",
                        help="fewer plans; skip the 1,000-task part")
    parser.add_argument("--skip-scale", action="store_true", help="skip the 1,000-task part")
    parser.add_argument("--skip-solve", action="store_true", help="skip the whole solves")
    parser.add_argument("--skip-virtual", action="store_true",
                        help="skip the paper-virtual plans")
    parser.add_argument("--scale-time-limit", type=float, default=60.0)
    parser.add_argument("--scale-ga", type=float, default=0.0, metavar="S",
                        help="also time a small GA run on the 1,000-task case (S seconds)")
    parser.add_argument("--lazy-all", action="store_true",
                        help="FlightData.lazy for the 1,000-task case (refines every route "
                             "first: about 20 min here)")
    parser.add_argument("--only", default=None,
                        help="comma-separated parts: virtual, scale, solve, dense, busy")
    parser.add_argument("--dense-time-limit", type=float, default=120.0)
    parser.add_argument("--busy-plans", nargs="*", default=[],
                        help="busy-virtual plan files whose routes to deconflict")
    args = parser.parse_args()
    if args.only is not None:
        only = {p.strip() for p in args.only.split(",")}
        args.skip_virtual = "virtual" not in only
        args.skip_scale = "scale" not in only
        args.skip_solve = "solve" not in only
    else:
        only = {"virtual", "scale", "solve", "dense", "busy"}
    started = time.perf_counter()
    _warm_up()
    out: dict = {"machine": {"cores": os.cpu_count(), "python": platform.python_version(),
                             "processor": platform.machine(),
                             "load_average_at_start": list(os.getloadavg())}}
    if not args.skip_virtual:
        out["paper_virtual"] = paper_virtual_part(args.quick)
    if not (args.quick or args.skip_scale):
        out["scale"] = scale_part(args.scale_time_limit, args.scale_ga, args.lazy_all)
    if not args.skip_solve:
        out["whole_solve"] = whole_solve_part(args.quick)
    if "dense" in only:
        out["dense"] = dense_part(args.dense_time_limit)
    if "busy" in only:
        out["busy"] = busy_part(args.busy_plans, 60.0)
    out["machine"]["load_average_at_end"] = list(os.getloadavg())
    out["total_s"] = round(time.perf_counter() - started, 1)
    print(json.dumps(out, indent=1, default=str))


if __name__ == "__main__":
    main()
