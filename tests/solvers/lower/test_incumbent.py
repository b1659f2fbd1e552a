"""Lower level: the incumbent handed to the exact backends never cuts off the optimum, and
the least holds / repaired holds it comes from are feasible and never below the optimum."""

from __future__ import annotations

import dataclasses
import random

import numpy as np
import pytest

from mctp.models.lower import build_holding_problem, check_holds
from mctp.models.upper import AllocationPlan, UavRoute
from mctp.solvers.lower import cpsat, fixed_sides, greedy, pyomo_milp
from tests.solvers.lower.setting import holding_inputs


def conflicting_problems(scenario, flight_data, mode: str, count: int, seed: int = 3):
    """Holding problems of random plans (4 drones x 3 tasks, 40 m) that conflict at zero."""
    scenario = dataclasses.replace(scenario, conflicts=dataclasses.replace(
        scenario.conflicts, separation_m=40.0, mode=mode))
    problem, xyz, cache = holding_inputs(scenario, flight_data)
    rng = random.Random(seed)
    m, n = problem.n_stations, problem.n_tasks
    out = []
    while len(out) < count:
        starts = rng.sample(range(m), 4)
        ends = rng.sample(starts, 4)
        tasks = rng.sample(range(n), 12)
        plan = AllocationPlan(tuple(UavRoute(starts[d], tuple(m + t for t in tasks[3 * d:
                                                                               3 * d + 3]),
                                             ends[d]) for d in range(4)))
        holding = build_holding_problem(problem, plan, cache, xyz, scenario.conflicts)
        if not check_holds(holding, np.zeros(holding.n_holds))[0]:
            out.append(holding)
    return out


@pytest.fixture(scope="module", params=["exact", "grid"])
def problems(request, virtual_scenario, virtual_flight_data):
    return conflicting_problems(virtual_scenario, virtual_flight_data, request.param, 3)


def test_highs_cutoff_keeps_the_optimum(problems):
    """HiGHS with an incumbent as its cutoff (priority planning's holds, or the optimum
    itself) proves the same optimum as without one."""
    for holding in problems:
        plain = pyomo_milp.solve_highs(holding)
        assert plain.status == "optimal"
        start = np.array(greedy.solve_one(holding).holds_s)
        for incumbent in (start, np.array(plain.holds_s)):
            result = pyomo_milp.solve_highs(holding, incumbent=incumbent)
            assert result.status == "optimal", result.message
            assert check_holds(holding, np.array(result.holds_s), tol=1e-5)[0]
            assert result.objective == pytest.approx(plain.objective, abs=1e-4)


def test_cpsat_hint_keeps_the_optimum(problems):
    """CP-SAT with priority planning's holds as its hint proves the same optimum."""
    for holding in problems:
        plain = cpsat.solve_one(holding)
        hinted = cpsat.solve_one(holding, incumbent=greedy.solve_one(holding).holds_s)
        assert hinted.status == plain.status == "optimal"
        assert hinted.objective == pytest.approx(plain.objective, abs=1e-6)


def test_least_and_repaired_holds_are_feasible_and_never_below_the_optimum(problems):
    """The least holds of priority planning's sides are feasible and no larger; holds
    repaired from zero holds (every conflict broken) or from a relaxation's optimum (only
    the conflicts at zero hold kept) are feasible, and none beats the optimum."""
    for holding in problems:
        optimum = pyomo_milp.solve_highs(holding).objective
        start = np.array(greedy.solve_one(holding).holds_s)
        least = fixed_sides.least_holds(holding, start)
        assert check_holds(holding, least, tol=1e-6)[0]
        assert holding.objective(least) <= holding.objective(start) + 1e-9
        assert holding.objective(least) >= optimum - 1e-4
        zero = np.zeros(holding.n_holds)
        broken = np.zeros(holding.n_disjunctions, dtype=bool)
        broken[check_holds(holding, zero)[1]] = True
        relaxed = dataclasses.replace(
            holding, disjunctions=holding.disjunctions[broken], bounds=holding.bounds[broken],
            kinds=tuple(np.array(holding.kinds)[broken]),
            labels=tuple(np.array(holding.labels)[broken]))
        relaxation = np.array(pyomo_milp.solve_highs(relaxed).holds_s)
        for holds, keep in ((zero, None), (relaxation, broken)):
            repaired = fixed_sides.repair_holds(holding, holds, keep=keep)
            if repaired is not None:
                assert check_holds(holding, repaired, tol=1e-6)[0]
                assert holding.objective(repaired) >= optimum - 1e-4
