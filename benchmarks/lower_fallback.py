"""Priority planning as the lower level's guaranteed answer: its time on hard cases.

Prints one JSON document::

    .venv/bin/python benchmarks/lower_fallback.py [SCENARIO.toml PLAN.json ...]

1. ``long_wait``: a hand-built holding problem in which one drone must wait 99,950 s on
   the ground behind another (30 holds, a sortie endurance that allows 200 s in the
   air; the problem of ``tests/solvers/lower/test_fallback.py``). Per backend: time,
   termination, total hold, feasibility (:func:`mctp.models.lower.check_holds`), with
   ``greedy`` at a 1 s limit and the exact backends at 1 ms (their fallback's budget,
   ``mctp.solvers.lower.by_parts.FALLBACK_MIN_S``, is what finds the holds). Before the
   take-off wait jumped by the stuck hold's need, priority planning tried one second
   more at a time and timed out here ("no feasible hold found within the time limit").
2. ``plans``: for each scenario/plan pair given (e.g. a hold-free plan of busy-virtual),
   the holding problem of the plan's routes, priority planning's time and total, and
   ``highs`` at 2 s (the GA loop's cap) and at 1 ms. Target: priority planning well
   under a second, every answer feasible.
"""

from __future__ import annotations

import json
import sys
import time

import numpy as np

from mctp.models.lower import HoldingProblem, check_holds
from mctp.solvers.registry import get_lower

WAIT_S = 100_000.0
N_HOLDS = 30


def long_wait_problem() -> HoldingProblem:
    """Drone ``b`` must wait ``WAIT_S - 50`` s, mostly on the ground."""
    const = [0.0, WAIT_S] + [10.0 * j for j in range(N_HOLDS + 1)]
    last = [0, 0] + [min(j + 1, N_HOLDS) for j in range(N_HOLDS + 1)]
    visit, takeoff, landing = 2 + 5, 2, 2 + N_HOLDS
    return HoldingProblem(
        uav_ids=("a", "b"), hold_owner=np.array([(1, p) for p in range(-1, N_HOLDS - 1)]),
        event_const=np.array(const), event_first=np.zeros(len(const), dtype=np.int64),
        event_last=np.array(last), disjunctions=np.array([[visit, 0, 1, visit]]),
        bounds=np.array([[-5.0, 0.0]]), kinds=("hover-hover",), labels=("a / b",),
        hold_cap_s=1e6, horizon_s=2 * WAIT_S, linear=np.array([[landing, takeoff]]),
        linear_bounds=np.array([500.0]), end_events=np.array([1, landing]))


def run(problem: HoldingProblem, name: str, limit: float) -> dict:
    """One backend's solve: time, termination, total hold and feasibility."""
    t0 = time.perf_counter()
    result = get_lower(name).solve(problem, time_limit_s=limit)
    seconds = time.perf_counter() - t0
    holds = None if result.holds_s is None else np.array(result.holds_s)
    return {"backend": name, "time_limit_s": limit, "seconds": round(seconds, 3),
            "termination": result.termination,
            "total_hold_s": None if holds is None else round(problem.objective(holds), 3),
            "feasible": holds is not None and bool(check_holds(problem, holds, 1e-5)[0])}


def plan_problem(scenario_path: str, plan_path: str) -> HoldingProblem:
    """The holding problem of a plan file's routes (geometry from the cache)."""
    from mctp.geometry.conflicts.offsets import ForbiddenOffsetCache
    from mctp.models.lower import build_holding_problem
    from mctp.models.upper import AllocationProblem
    from mctp.pipeline.built_legs import on_built_legs
    from mctp.pipeline.geometry import cached_flight_data_for
    from mctp.plans.plan_file import read_plan_file
    from mctp.plans.schedule import allocation_plan
    from mctp.scenario.definition import load_scenario

    scenario = load_scenario(scenario_path)
    flight_data, _ = cached_flight_data_for(scenario, use_cache=True)
    problem = AllocationProblem.from_flight_data(scenario, flight_data)
    plan = allocation_plan(read_plan_file(plan_path), problem)
    problem, flight_data, _ = on_built_legs(problem, plan, flight_data)
    cache = ForbiddenOffsetCache(lambda key: flight_data.leg(*key))
    xyz = np.array([t.xyz for t in scenario.terminals])
    return build_holding_problem(problem, plan, cache, xyz, scenario.conflicts)


def main(argv: list[str]) -> None:
    problem = long_wait_problem()
    out = {"long_wait": [run(problem, "greedy", 1.0)] + [
        run(problem, name, 1e-3) for name in ("highs", "cbc", "cpsat")], "plans": []}
    for scenario_path, plan_path in zip(argv[::2], argv[1::2], strict=True):
        holding = plan_problem(scenario_path, plan_path)
        out["plans"].append({"scenario": scenario_path, "plan": plan_path,
                             "disjunctions": holding.n_disjunctions, "holds": holding.n_holds,
                             "runs": [run(holding, "greedy", 60.0), run(holding, "highs", 2.0),
                                      run(holding, "highs", 1e-3)]})
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
