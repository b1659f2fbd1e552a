"""The whole pipeline: geometry, the upper level, (later) the lower level, a timed plan.

``solve(scenario, upper=..., lower=...)`` builds the control network and flight data,
solves the upper level with the named backend, and returns a :class:`Schedule` whose
objective block is the evaluator's verdict. The lower level (holding-time assignment)
is not in yet: ``lower`` must be ``"none"``.
"""

from __future__ import annotations

import time

import numpy as np

from mctp.errors import InputError
from mctp.geometry.conflicts import conflict_report
from mctp.geometry.flight_data import FlightData
from mctp.geometry.network import network_for
from mctp.models.schedule import Schedule, build_schedule, timelines
from mctp.models.upper import AllocationProblem
from mctp.solvers.registry import get_upper

LOWER_CHOICES = ("none",)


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
    backend = get_upper(upper)
    if lower not in LOWER_CHOICES:
        raise InputError(f"unknown lower solver '{lower}'; choose from: "
                         f"{', '.join(LOWER_CHOICES)} (the lower level is not built yet)")
    solve_upper = backend.load()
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
    return build_schedule(
        problem, result.plan, flight_data.leg, xyz, scenario=scenario.name, upper=upper,
        lower=lower, seed=seed, objective=result.evaluation.as_dict(),
        conflicts={"before": before, "after": before},
        stats={"status": result.status, "feasible": result.evaluation.feasible,
               "violations": list(result.evaluation.violations),
               "upper_runtime_s": round(result.runtime_s, 3), "iterations": result.iterations,
               "geometry_s": round(geometry_s, 3),
               "history": [list(h) for h in result.history[-200:]]})
