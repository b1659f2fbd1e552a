"""Upper-level figures: objective against time for each backend, and the GA's speed.

Prints one JSON document::

    .venv/bin/python benchmarks/upper.py [--time-limit S] [--tsplib]

Cases: paper-virtual (50 tasks, 10 stations, q1 = 0.05 and 0.5) and a 20-task
real-city-scale scenario with a 30 min endurance. For each available backend: the
convergence history (seconds, best F) and the final raw objectives. Also the GA's
wall time at 200 x 200 on paper-virtual and 500 x 500 on the 20-task case (targets:
<= 8 s and <= 10 s on 2 cores). ``--tsplib`` adds the TSPLIB cases of the issue.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import time
from pathlib import Path

from mctp.models.tsplib import read_tsplib, tsplib_answer, tsplib_problem
from mctp.models.upper import AllocationProblem
from mctp.pipeline.geometry import flight_data_for
from mctp.scenario.presets import paper_virtual, real_scale
from mctp.solvers.registry import UPPER_BACKENDS

TSPLIB = Path(__file__).resolve().parents[2] / "shared" / "benchmarks" / "tsplib"


def _problem(scenario, q1: float | None = None) -> AllocationProblem:
    if q1 is not None:
        scenario = dataclasses.replace(
            scenario, objective=dataclasses.replace(scenario.objective, q1=q1))
    return AllocationProblem.from_flight_data(scenario, flight_data_for(scenario))


def _run(name: str, problem: AllocationProblem, time_limit: float, params=None) -> dict:
    backend = UPPER_BACKENDS[name]
    if not backend.available():
        return {"backend": name, "available": False}
    solve = backend.load()
    t0 = time.perf_counter()
    result = solve(problem, seed=1, time_limit_s=time_limit, params=params)
    wall = time.perf_counter() - t0
    ev = result.evaluation
    return {"backend": name, "status": result.status, "wall_s": round(wall, 2),
            "feasible": bool(ev and ev.feasible), "F": round(result.objective, 5),
            "f1": ev.f1_uavs if ev else None,
            "f2_m": round(ev.f2_distance_m, 1) if ev else None,
            "f3_s": round(ev.f3_makespan_s, 1) if ev else None,
            "bound": result.bound,
            "history": [[round(t, 2), round(f, 5)] for t, _, f in result.history[:: max(
                1, len(result.history) // 25)]]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time-limit", type=float, default=20.0)
    parser.add_argument("--tsplib", action="store_true")
    args = parser.parse_args()
    out: dict = {"machine": {"cores": os.cpu_count()}, "cases": []}
    virtual = paper_virtual()
    real = real_scale(n_tasks=20, n_stations=5)
    problems = {f"paper-virtual q1={q1}": _problem(virtual, q1) for q1 in (0.05, 0.5)}
    problems["real-scale 20 tasks"] = _problem(real)
    # warm the numba caches so that the GA timings are of the search, not compilation
    UPPER_BACKENDS["deap"].load()(problems["real-scale 20 tasks"], params={"generations": 2})
    for label, problem in problems.items():
        runs = [_run(name, problem, args.time_limit) for name in ("deap", "ortools")]
        out["cases"].append({"case": label, "tasks": problem.n_tasks, "runs": runs})
    ga = []
    for label, params in (("paper-virtual q1=0.05", {"population": 200, "generations": 200}),
                          ("real-scale 20 tasks", {"population": 500, "generations": 500})):
        t0 = time.perf_counter()
        result = UPPER_BACKENDS["deap"].load()(problems[label], seed=1, params=params)
        ga.append({"case": label, **params, "wall_s": round(time.perf_counter() - t0, 2),
                   "F": round(result.objective, 5), "f1": result.evaluation.f1_uavs,
                   "feasible": result.evaluation.feasible})
    out["ga_speed"] = ga
    if args.tsplib:
        rows = []
        for name, uavs, objective, distances, reference in (
                ("eil51", 1, "minsum", "tsplib", 426), ("berlin52", 1, "minsum", "tsplib", 7542),
                ("eil51", 2, "minmax", "euclidean", 222.73)):
            problem = tsplib_problem(read_tsplib(TSPLIB / f"{name}.tsp"), uavs, objective,
                                     distances)
            for backend in ("deap", "ortools"):
                solve = UPPER_BACKENDS[backend].load()
                t0 = time.perf_counter()
                params = {"generations": 100000, "memetic": 4, "ils_iterations": 20,
                          "stall_generations": 100} if backend == "deap" else None
                result = solve(problem, seed=1, time_limit_s=60.0, params=params)
                value = tsplib_answer(problem, result.plan, objective)["objective"]
                rows.append({"instance": name, "uavs": uavs, "objective": objective,
                             "backend": backend, "value": value, "reference": reference,
                             "gap_pct": round(100 * (value - reference) / reference, 2),
                             "wall_s": round(time.perf_counter() - t0, 1)})
        out["tsplib"] = rows
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
