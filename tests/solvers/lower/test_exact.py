"""The holding-time assignment: MILP backends agree and their holds remove the conflicts."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mctp.models.lower import build_holding_problem, check_holds
from mctp.plans.schedule import build_schedule
from mctp.plans.validate import validate
from mctp.solvers.registry import get_lower, get_upper
from tests.solvers.lower.setting import holding_inputs


def solve_deap(problem, **kwargs):
    """The GA through the registry (params, time limit as ``mctp solve`` gives them)."""
    return get_upper("deap").solve(problem, **kwargs)


def solve_milp(holding, solver="highs"):
    """The holding MILP by parts (the registry's ``highs`` or ``cbc``)."""
    return get_lower(solver).solve(holding)


def solve_cpsat(holding):
    """CP-SAT by parts (the registry's ``cpsat``)."""
    return get_lower("cpsat").solve(holding)


@pytest.fixture(scope="module")
def conflicting(virtual_scenario, virtual_flight_data):
    """An upper-level plan of paper-virtual (q1 = 0.5) with conflicts at zero holds."""
    scenario = dataclasses.replace(virtual_scenario, objective=dataclasses.replace(
        virtual_scenario.objective, q1=0.5))
    problem, xyz, cache = holding_inputs(scenario, virtual_flight_data)
    for seed in range(1, 30):
        # the paper's GA without the memetic step: its plans often conflict
        plan = solve_deap(problem, seed=seed, params={"generations": 80, "memetic": 0,
                                                      "offspring_ls": 0.0}).plan
        holding = build_holding_problem(problem, plan, cache, xyz, scenario.conflicts)
        if not check_holds(holding, np.zeros(holding.n_holds))[0]:
            return scenario, problem, plan, holding, xyz
    pytest.skip("no seed gave a conflicting plan")


def test_highs_and_cbc_agree_and_deconflict(conflicting, virtual_flight_data):
    """HiGHS and CBC find the same optimal total hold; the validator finds no conflict left."""
    scenario, problem, plan, holding, xyz = conflicting
    highs = solve_milp(holding, solver="highs")
    cbc = solve_milp(holding, solver="cbc")
    cpsat = solve_cpsat(holding)
    assert highs.status == cbc.status == cpsat.status == "optimal"
    assert highs.objective == pytest.approx(cbc.objective, abs=1e-4)
    # CP-SAT works in 1 ms units with conservative rounding: never better, ~1 ms per hold
    assert highs.objective - 1e-6 <= cpsat.objective <= highs.objective + 2e-3 * holding.n_holds
    assert check_holds(holding, np.array(cpsat.holds_s))[0]
    assert highs.objective > 0
    assert check_holds(holding, np.array(highs.holds_s))[0]
    holds = {tuple(map(int, holding.hold_owner[i])): v for i, v in enumerate(highs.holds_s)
             if v > 0}
    schedule = build_schedule(problem, plan, virtual_flight_data.leg, xyz, holds_s=holds)
    report = validate(scenario, schedule)
    assert not [v for v in report.violations if v.rule in ("separation", "stations")]


def test_hold_cap_too_small_is_infeasible(conflicting):
    """A hold cap below what the conflicts need makes the lower level infeasible, reported."""
    *_, holding, _ = conflicting
    need = solve_milp(holding, solver="highs").objective
    capped = dataclasses.replace(holding, hold_cap_s=0.0)
    for result in (solve_milp(capped, solver="highs"), solve_cpsat(capped)):
        assert need > 0 and result.status == "infeasible" and result.holds_s is None
