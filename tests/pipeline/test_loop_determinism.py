"""The bilevel loop's lower solves stop on a deterministic work limit: the loop's answers
do not depend on its wall-clock backstop (nor on the machine's load) until that is reached,
and a backstop that is reached is reported."""

from __future__ import annotations

import dataclasses
import random

import numpy as np
import pytest

from mctp.solvers.registry import get_lower
from mctp.solvers.stop import WorkLimit

pytest.importorskip("highspy")

#: Binds first on the plans below (one node per MILP).
TINY = WorkLimit(nodes=1, deterministic_s=0.01)


@pytest.fixture(scope="module")
def crowded(virtual_scenario, virtual_flight_data):
    """Paper-virtual at 60 m separation and two plans of six drones with four random
    tasks each (their holding problems need branching)."""
    from mctp.models.upper import AllocationPlan, AllocationProblem, UavRoute

    scenario = dataclasses.replace(virtual_scenario, conflicts=dataclasses.replace(
        virtual_scenario.conflicts, separation_m=60.0))
    problem = AllocationProblem.from_flight_data(scenario, virtual_flight_data)
    m, n = problem.n_stations, problem.n_tasks
    plans = []
    for seed in (12, 13):
        rng = random.Random(seed)
        starts = rng.sample(range(m), 6)
        tasks = rng.sample(range(n), 24)
        plans.append(AllocationPlan(tuple(
            UavRoute(starts[d], tuple(m + t for t in tasks[4 * d:4 * d + 4]), starts[d])
            for d in range(6))))
    return scenario, problem, plans


def _oracle(crowded, data, time_limit_s, work_limit, terminations):
    from mctp.geometry.conflicts.offsets import ForbiddenOffsetCache
    from mctp.pipeline.oracle import HoldOracle

    scenario, problem, _ = crowded
    highs = get_lower("highs").load()

    def solve(holding, **kw):
        result = highs(holding, **kw)
        terminations.append(result.termination)
        return result

    xyz = np.array([t.xyz for t in scenario.terminals])
    cache = ForbiddenOffsetCache(lambda key: data.leg(*key))
    # no screen: every plan that needs holds goes to HiGHS
    return HoldOracle(problem, cache, xyz, scenario.conflicts, solve,
                      time_limit_s=time_limit_s, work_limit=work_limit)


def test_loop_answers_the_same_with_a_tight_or_a_loose_backstop(crowded,
                                                                 virtual_flight_data):
    """The same plans get the same holds (and the loop the same counts) with a 5 s and a
    1,000 s backstop: the work limit stopped the solves (``iteration_limit``), the clock
    never did. With the wall clock alone (the loop before the work limit) a short
    budget is what stops them on these plans."""
    plans = crowded[2]
    runs = []
    for limit in (5.0, 1000.0):
        terminations: list[str] = []
        oracle = _oracle(crowded, virtual_flight_data, limit, TINY, terminations)
        answers = [oracle(plan) for plan in plans]
        assert oracle.solves >= 1 and "iteration_limit" in terminations
        assert oracle.wall_stops == 0
        runs.append((answers, oracle.solves, terminations))
    assert runs[0] == runs[1]
    clocked: list[str] = []
    oracle = _oracle(crowded, virtual_flight_data, 0.02, None, clocked)
    for plan in plans:
        oracle(plan)
    assert oracle.wall_stops >= 1 and "time_limit" in clocked


def test_a_reached_backstop_is_reported(small, monkeypatch):
    """``stats["loop"]["wall_stops"]`` counts the loop's lower calls that ran to the
    backstop: none at the default, every one at a backstop of a nanosecond."""
    import mctp.pipeline.bilevel as bilevel
    import mctp.pipeline.oracle as oracle

    scenario, data = small
    params = {"population": 8, "generations": 3}
    plain = bilevel.solve(scenario, upper="deap", lower="highs", seed=1, params=params,
                          flight_data=data)
    assert plain.stats["loop"]["wall_stops"] == 0
    assert plain.stats["loop"]["screened"] >= 1
    monkeypatch.setattr(oracle, "LOOP_TIME_LIMIT_S", 1e-9)
    cut = bilevel.solve(scenario, upper="deap", lower="highs", seed=1, params=params,
                        flight_data=data)
    loop = cut.stats["loop"]
    assert loop["wall_stops"] == loop["screened"] + loop["solves"] >= 1
