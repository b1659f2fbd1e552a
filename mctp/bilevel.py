"""The whole pipeline: geometry, the upper level, the lower level, a timed plan.

``solve(scenario, upper=..., lower=...)`` builds the control network and flight data,
solves the upper level with the named backend, then (unless ``lower="none"``) assigns
the holds that remove every conflict of the final plan with the named lower backend, and
returns a :class:`Schedule` whose objective block is the evaluator's verdict with the
holds counted. Holding inside the upper search (the paper's loop) is not in yet: the
lower level deconflicts the upper level's best plan.
"""

from __future__ import annotations

import time

import numpy as np

from mctp.errors import InputError
from mctp.geometry.conflicts import ForbiddenOffsetCache, conflict_report
from mctp.geometry.flight_data import FlightData
from mctp.geometry.network import network_for
from mctp.models.lower import build_holding_problem
from mctp.models.schedule import Schedule, build_schedule, timelines
from mctp.models.upper import AllocationProblem, evaluate
from mctp.solvers.registry import get_lower, get_upper


def solve(scenario, upper: str = "deap", lower: str = "none", seed: int = 0,
          time_limit_s: float | None = None, params: dict | None = None,
          progress: bool = False, flight_data: FlightData | None = None) -> Schedule:
    """Plan ``scenario`` end to end; see the module docstring.

    Parameters
    ----------
    scenario
        A :class:`mctp.scenario.Scenario`.
    upper, lower
        Backend names (``mctp solvers`` lists them).
    seed
        Seed of the randomised backends.
    time_limit_s
        Wall-clock limit of the upper level's search.
    params
        Backend parameters (for ``deap``: population, generations, ...).
    progress
        Show progress bars.
    flight_data
        Precomputed flight data of this scenario (else built here).
    """
    solve_upper = get_upper(upper).load()
    solve_lower = None if lower == "none" else get_lower(lower).load()
    t0 = time.perf_counter()
    if flight_data is None:
        network = network_for(scenario, progress=progress)
        flight_data = FlightData.compute(scenario, network, progress=progress)
    geometry_s = time.perf_counter() - t0
    problem = AllocationProblem.from_flight_data(scenario, flight_data)
    result = solve_upper(problem, seed=seed, time_limit_s=time_limit_s, params=params,
                         progress=progress)
    if result.plan is None or result.evaluation is None:
        raise InputError(f"upper solver '{upper}' found no plan ({result.status}: "
                         f"{result.message})")
    xyz = np.array([t.xyz for t in scenario.terminals])
    schedule = build_schedule(problem, result.plan, flight_data.leg, xyz)
    before = conflict_report(timelines(schedule), scenario.conflicts).count
    holds: dict = {}
    evaluation = result.evaluation
    lower_stats: dict = {}
    if solve_lower is not None:
        cache = ForbiddenOffsetCache(lambda key: flight_data.leg(*key))
        holding = build_holding_problem(problem, result.plan, cache, xyz, scenario.conflicts)
        low = solve_lower(holding, time_limit_s=time_limit_s if time_limit_s else 60.0)
        lower_stats = {"lower_status": low.status, "lower_runtime_s": round(low.runtime_s, 3),
                       "lower_bound": low.bound, "lower_gap": low.gap,
                       "disjunctions": holding.n_disjunctions}
        if low.holds_s is None:
            raise InputError(f"lower solver '{lower}' found no conflict-free holds "
                             f"({low.status}: {low.message})")
        holds = {tuple(map(int, holding.hold_owner[i])): float(h)
                 for i, h in enumerate(low.holds_s) if h > 1e-9}
        evaluation = evaluate(problem, result.plan, holds)
        schedule = build_schedule(problem, result.plan, flight_data.leg, xyz, holds_s=holds)
    after = conflict_report(timelines(schedule), scenario.conflicts).count
    return build_schedule(
        problem, result.plan, flight_data.leg, xyz, holds_s=holds, scenario=scenario.name,
        upper=upper, lower=lower, seed=seed, objective=evaluation.as_dict(),
        conflicts={"before": before, "after": after},
        stats={"status": result.status, "feasible": evaluation.feasible,
               "violations": list(evaluation.violations),
               "upper_runtime_s": round(result.runtime_s, 3), "iterations": result.iterations,
               "geometry_s": round(geometry_s, 3), **lower_stats,
               "history": [list(h) for h in result.history[-200:]]})
