"""The GA's time limit with a slow lower level in its fitness (the bilevel loop): the run
stops within one oracle call of the limit, never starts one past it, and still returns a
plan scored with its holds."""

from __future__ import annotations

import time

import pytest

from mctp.solvers.registry import get_upper
from tests.solvers.upper.test_milp import random_problem

pytest.importorskip("deap")

solve_deap = get_upper("deap").solve

SLEEP_S = 0.5  # one fake lower solve
LIMIT_S = 1.0


class SlowOracle:
    """A hold oracle that takes ``SLEEP_S`` per plan and finds 1000 s of holding
    before the first take-off of every plan; records when each call starts."""

    def __init__(self) -> None:
        self.starts: list[float] = []
        self.plans: set = set()

    def __call__(self, plan) -> dict:
        self.starts.append(time.perf_counter())
        self.plans.add(plan)
        time.sleep(SLEEP_S)
        return {(0, -1): 1000.0}


def test_time_limit_holds_with_a_slow_hold_oracle():
    """Every generation would need 2-4 slow calls (1-2 s): the run still ends within one
    call of the limit, no call starts past it, and the plan returned was re-scored."""
    problem = random_problem(5, 15, 4)
    solve_deap(problem, params={"population": 4, "generations": 1})  # numba compiles
    oracle = SlowOracle()
    t0 = time.perf_counter()
    result = solve_deap(problem, seed=3, time_limit_s=LIMIT_S, hold_oracle=oracle,
                        params={"population": 20, "generations": 10_000, "hold_elite": 2})
    wall = time.perf_counter() - t0
    assert result.termination == "time_limit"
    assert wall <= LIMIT_S + SLEEP_S + 0.4, wall  # at most the call under way, + overhead
    assert result.runtime_s <= wall
    assert max(oracle.starts) - t0 <= LIMIT_S + 0.05
    assert result.plan in oracle.plans  # the best plan's F is its true (held) F
    assert result.history[-1][2] > result.objective  # ... which counts the hold


def test_no_time_limit_keeps_the_trajectory_with_an_oracle():
    """Without a limit the loop's run is the same as before: a generous limit (never
    reached) gives the same history and plan as none."""
    problem = random_problem(6, 10, 3)
    params = {"population": 16, "generations": 8, "hold_elite": 2}
    free = solve_deap(problem, seed=1, hold_oracle=lambda plan: {(0, -1): 1.0}, params=params)
    limited = solve_deap(problem, seed=1, time_limit_s=3600.0,
                         hold_oracle=lambda plan: {(0, -1): 1.0}, params=params)
    assert free.plan == limited.plan
    assert [h[1:] for h in free.history] == [h[1:] for h in limited.history]


def test_hold_oracle_past_its_deadline_raises_and_memoises_nothing(virtual_scenario,
                                                                    virtual_flight_data):
    """Past the deadline a plan not answered before gets no answer (OutOfTimeError, not
    memoised: the build stops at the deadline); one answered before keeps its holds; and
    a plan that needs holds gets, before the deadline, the same total as with none."""
    import numpy as np

    from mctp.errors import OutOfTimeError
    from mctp.geometry.conflicts.offsets import ForbiddenOffsetCache
    from mctp.models.upper import AllocationProblem
    from mctp.pipeline.oracle import HoldOracle
    from mctp.solvers.registry import get_lower

    problem = AllocationProblem.from_flight_data(virtual_scenario, virtual_flight_data)
    xyz = np.array([t.xyz for t in virtual_scenario.terminals])
    cache = ForbiddenOffsetCache(lambda key: virtual_flight_data.leg(*key))
    args = (problem, cache, xyz, virtual_scenario.conflicts, get_lower("highs").load())
    free = HoldOracle(*args)
    timed = HoldOracle(*args, deadline=time.perf_counter() + 600.0)
    plans = [solve_deap(problem, seed=seed, params={"population": 4, "generations": 0}).plan
             for seed in range(4)]  # random plans: the GA's initial individuals
    first = timed(plans[0])
    assert first is not None and first == free(plans[0])
    timed.deadline = time.perf_counter() - 1.0  # time is up
    assert timed(plans[0]) == first  # memoised
    for plan in plans[1:]:
        with pytest.raises(OutOfTimeError):
            timed(plan)
        assert plan not in timed.memo


class ScriptedOracle:
    """Answers ``answers`` in turn (``None``: no holds exist), then runs out of time."""

    def __init__(self, *answers) -> None:
        self.answers = list(answers)
        self.plans: list = []

    def __call__(self, plan):
        from mctp.errors import OutOfTimeError

        if not self.answers:
            raise OutOfTimeError("scripted")
        self.plans.append(plan)
        return self.answers.pop(0)


def test_a_plan_scored_with_holds_is_returned_when_there_is_one():
    """The first plan has no holds, the second has (10 s), then time is up: the second is
    returned, though hold-free plans of lower F were left unscored."""
    problem = random_problem(5, 12, 3)
    oracle = ScriptedOracle(None, {(0, -1): 10.0})
    result = solve_deap(problem, seed=2, hold_oracle=oracle,
                        params={"population": 20, "generations": 5, "hold_elite": 2})
    assert result.plan == oracle.plans[1]
    assert result.extras["holds_known"] and result.solution_status == "feasible"


def test_with_no_scored_plan_the_one_known_without_holds_is_not_returned():
    """The first plan has no holds, then time is up: a plan whose holds are unknown is
    returned (the final lower solve may deconflict it), not the one known to have none."""
    problem = random_problem(5, 12, 3)
    oracle = ScriptedOracle(None)
    result = solve_deap(problem, seed=2, hold_oracle=oracle,
                        params={"population": 20, "generations": 5, "hold_elite": 2})
    assert result.plan != oracle.plans[0]
    assert not result.extras["holds_known"] and result.solution_status == "feasible"


def test_holding_problem_build_stops_at_its_deadline(small):
    """A build given a deadline already past raises OutOfTimeError; a generous one builds
    the same problem as none."""
    import numpy as np

    from mctp.errors import OutOfTimeError
    from mctp.geometry.conflicts.offsets import ForbiddenOffsetCache
    from mctp.models.lower import build_holding_problem
    from mctp.models.upper import AllocationProblem

    scenario, data = small
    problem = AllocationProblem.from_flight_data(scenario, data)
    plan = solve_deap(problem, seed=1, params={"population": 4, "generations": 0}).plan
    xyz = np.array([t.xyz for t in scenario.terminals])
    cache = ForbiddenOffsetCache(lambda key: data.leg(*key))
    args = (problem, plan, cache, xyz, scenario.conflicts)
    with pytest.raises(OutOfTimeError):
        build_holding_problem(*args, deadline=time.perf_counter() - 1.0)
    timed = build_holding_problem(*args, deadline=time.perf_counter() + 600.0)
    free = build_holding_problem(*args)
    assert timed.n_disjunctions == free.n_disjunctions > 0
    assert np.array_equal(timed.disjunctions, free.disjunctions)


def test_screened_hold_oracle_keeps_valid_holds_no_worse_than_the_screen(small):
    """With priority planning as its screen the oracle answers valid holds for every plan
    that has some, never more holding than the screen found, and solves exactly every
    plan that the screen's bounds do not settle."""
    import numpy as np

    pytest.importorskip("ortools")

    from mctp.geometry.conflicts.offsets import ForbiddenOffsetCache
    from mctp.models.lower import check_holds
    from mctp.models.upper import AllocationProblem
    from mctp.pipeline.oracle import HoldOracle
    from mctp.solvers.registry import get_lower

    scenario, data = small
    problem = AllocationProblem.from_flight_data(scenario, data)
    xyz = np.array([t.xyz for t in scenario.terminals])
    cache = ForbiddenOffsetCache(lambda key: data.leg(*key))
    greedy = get_lower("greedy").load()
    oracle = HoldOracle(problem, cache, xyz, scenario.conflicts, get_lower("cpsat").load(),
                        screen=greedy)
    held = 0
    for seed in range(8):
        plan = solve_deap(problem, seed=seed, params={"population": 4, "generations": 0}).plan
        holds = oracle(plan)
        holding = oracle.holding(plan)
        if holds is None:
            continue
        array = oracle.holds[plan]
        assert check_holds(holding, array)[0]
        assert holding.plan_holds(array) == holds
        screen = greedy(holding)
        if screen.holds_s is not None:
            assert holding.objective(array) <= holding.objective(screen.holds_s) + 1e-6
        held += holding.objective(array) > 0
    assert held
    assert oracle.screened == oracle.settled + oracle.solves
    assert oracle.solves >= 1  # the first plan that needs holds has no best to settle it
