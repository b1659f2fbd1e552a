"""Lower solves under a deterministic work limit (mctp.solvers.stop.WorkLimit): the answer
does not depend on the wall-clock budget as long as the budget is not reached."""

from __future__ import annotations

import dataclasses
import random

import numpy as np
import pytest

from mctp.errors import InputError
from mctp.models.lower import check_holds
from mctp.solvers.registry import get_lower
from mctp.solvers.stop import WorkLimit, time_limit

pytest.importorskip("highspy")

#: One branch-and-bound node per MILP, 10 ms of CP-SAT's deterministic time: binds on the
#: dense case below (HiGHS needs about 2 s and 5 rounds to prove its optimum).
TINY = WorkLimit(nodes=1, deterministic_s=0.01)


@pytest.fixture(scope="module")
def dense(virtual_scenario, virtual_flight_data):
    """Six drones with four random tasks each on paper-virtual at 60 m separation: 150
    disjunctions that zero holds leave broken, in parts that need branching."""
    from mctp.geometry.conflicts.offsets import ForbiddenOffsetCache
    from mctp.models.lower import build_holding_problem
    from mctp.models.upper import AllocationPlan, AllocationProblem, UavRoute

    scenario = dataclasses.replace(virtual_scenario, conflicts=dataclasses.replace(
        virtual_scenario.conflicts, separation_m=60.0))
    data = virtual_flight_data
    problem = AllocationProblem.from_flight_data(scenario, data)
    xyz = np.array([t.xyz for t in scenario.terminals])
    rng = random.Random(12)
    m, n = problem.n_stations, problem.n_tasks
    starts = [rng.randrange(m) for _ in range(6)]
    tasks = rng.sample(range(n), 24)
    plan = AllocationPlan(tuple(UavRoute(starts[d], tuple(m + t for t in tasks[4 * d:4 * d + 4]),
                                         starts[d]) for d in range(6)))
    cache = ForbiddenOffsetCache(lambda key: data.leg(*key))
    return build_holding_problem(problem, plan, cache, xyz, scenario.conflicts)


@pytest.fixture(scope="module")
def optimum(dense):
    """HiGHS's proven optimum of :func:`dense` (no work limit, no binding time limit)."""
    result = get_lower("highs").load()(dense, time_limit_s=1000.0)
    assert result.termination == "optimal"
    return result


def test_highs_under_a_work_limit_answers_the_same_for_any_wall_budget(dense, optimum):
    """The clock binds on this problem (a 0.05 s limit stops the plain solve), but under
    the work limit a 1 s budget and a 1,000 s one give the same holds, stopped by the work
    limit (not the clock), valid and no better than the proven optimum."""
    solve = get_lower("highs").load()
    clocked = solve(dense, time_limit_s=0.05)
    assert clocked.termination == "time_limit"  # the wall clock would decide here
    loose = solve(dense, time_limit_s=1000.0, work_limit=TINY)
    tight = solve(dense, time_limit_s=1.0, work_limit=TINY)
    assert tight.runtime_s < 1.0
    assert loose.termination == tight.termination == "iteration_limit"
    assert tight.holds_s == loose.holds_s
    assert check_holds(dense, np.array(tight.holds_s))[0]
    assert tight.objective >= optimum.objective - 1e-6


def test_the_loops_work_limit_keeps_the_optimum(dense, optimum):
    """The loop's own limit does not bind on this problem: the proven optimum."""
    from mctp.pipeline.oracle import LOOP_WORK_LIMIT

    held = get_lower("highs").load()(dense, time_limit_s=1000.0, work_limit=LOOP_WORK_LIMIT)
    assert held.termination == "optimal"
    assert held.objective == pytest.approx(optimum.objective, abs=1e-6)


def test_cpsat_stops_on_its_deterministic_time(dense):
    """CP-SAT (one worker) under 10 ms of deterministic time per model: stopped by that
    limit, with valid holds."""
    pytest.importorskip("ortools")
    result = get_lower("cpsat").load()(dense, time_limit_s=1000.0, work_limit=TINY)
    assert result.termination == "iteration_limit"
    assert check_holds(dense, np.array(result.holds_s))[0]


def test_work_limit_rides_along_a_time_limit():
    """A backend reads both limits from one criterion; a bad work limit is an input
    error."""
    stop = time_limit(5.0) | TINY
    assert stop.time_limit_s == 5.0 and stop.work_limit is TINY
    assert time_limit(5.0).work_limit is None
    assert not TINY(0.0)
    with pytest.raises(InputError, match="work limit"):
        WorkLimit(nodes=0, deterministic_s=1.0)


def test_cbc_infeasible_only_when_proven():
    """CBC's infeasible termination counts only when the run was not aborted: a run cut
    by its time limit before its first LP ended proves nothing (seen on CI with a 0.05 s
    limit: reported as an infeasible holding problem)."""
    from types import SimpleNamespace

    from pyomo.opt import SolverStatus, TerminationCondition

    from mctp.solvers.lower.pyomo_milp import _cbc_proved_infeasible

    def result(term, status):
        return SimpleNamespace(solver=SimpleNamespace(termination_condition=term,
                                                      status=status))

    assert _cbc_proved_infeasible(result(TerminationCondition.infeasible, SolverStatus.warning))
    assert _cbc_proved_infeasible(result(TerminationCondition.infeasibleOrUnbounded,
                                         SolverStatus.ok))
    assert not _cbc_proved_infeasible(result(TerminationCondition.infeasible,
                                             SolverStatus.aborted))
    assert not _cbc_proved_infeasible(result(TerminationCondition.maxTimeLimit,
                                             SolverStatus.aborted))
