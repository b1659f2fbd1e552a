"""The holding problem's rows of concurrent movements: zero holds break the same rows of
them as of the whole problem (``build_holding_problem(..., concurrent_only=True)``)."""

from __future__ import annotations

import dataclasses
import random

import numpy as np
import pytest

from mctp.models.lower import build_holding_problem, check_holds
from tests.solvers.lower.setting import separated_setting
from tests.solvers.lower.test_backends import random_plan


@pytest.fixture(scope="module")
def setting(virtual_scenario, virtual_flight_data):
    """Paper-virtual at 40 m separation (conflicts are common)."""
    return separated_setting(virtual_scenario, virtual_flight_data)


def _rows(holding) -> set:
    """Every disjunction of ``holding`` as a hashable row."""
    return {(tuple(row), tuple(bound), kind, label) for row, bound, kind, label in
            zip(holding.disjunctions.tolist(), holding.bounds.tolist(), holding.kinds,
                holding.labels, strict=True)}


def _broken(holding, holds) -> list:
    ok, broken = check_holds(holding, holds)
    return ok, sorted((holding.kinds[i], holding.labels[i]) for i in broken)


@pytest.mark.parametrize("buffer_s", [0.0, 6.0, 20.0])
def test_concurrent_rows_tell_zero_holds_as_the_whole_problem(setting, buffer_s):
    """On random plans the concurrent rows are a subset of the whole problem's (events,
    holds, stays and endurance rows equal), zero holds break the same rows of both, and
    plans both with and without conflicts at zero holds occur, as do plans whose
    concurrent rows are fewer."""
    scenario, problem, xyz, cache, _ = setting
    rules = dataclasses.replace(scenario.conflicts, time_buffer_s=buffer_s)
    rng = random.Random(3)
    verdicts, fewer = set(), 0
    for _ in range(25):
        plan = random_plan(rng, problem, rng.randint(2, 6), rng.randint(1, 4))
        full = build_holding_problem(problem, plan, cache, xyz, rules)
        part = build_holding_problem(problem, plan, cache, xyz, rules, concurrent_only=True)
        for name in ("hold_owner", "event_const", "event_first", "event_last", "linear",
                     "linear_bounds", "end_events", "hold_offset_s"):
            assert np.array_equal(getattr(full, name), getattr(part, name)), name
        assert part.hold_cap_s == full.hold_cap_s
        assert _rows(part) <= _rows(full)
        assert {r for r in _rows(full) if r[2] in ("station", "hover-hover")} <= _rows(part)
        zero = np.zeros(full.n_holds)
        verdict = _broken(full, zero)
        assert _broken(part, zero) == verdict
        verdicts.add(verdict[0])
        fewer += part.n_disjunctions < full.n_disjunctions
    assert verdicts == {True, False}
    assert fewer


def test_concurrent_only_is_ignored_in_grid_mode(setting):
    """In grid mode the whole problem is built either way."""
    scenario, problem, xyz, cache, _ = setting
    rules = dataclasses.replace(scenario.conflicts, mode="grid")
    plan = random_plan(random.Random(4), problem, 4, 3)
    full = build_holding_problem(problem, plan, cache, xyz, rules)
    part = build_holding_problem(problem, plan, cache, xyz, rules, concurrent_only=True)
    assert full.n_disjunctions > 0 and _rows(part) == _rows(full)


def test_oracle_settles_zero_hold_plans_without_the_whole_problem(setting):
    """The hold oracle answers ``{}`` for a plan that zero holds keep apart (and keeps no
    holding problem of it), and valid holds on the whole problem for one that needs some,
    as a lower solve of the whole problem decides."""
    from mctp.pipeline.oracle import HoldOracle
    from mctp.solvers.registry import get_lower

    scenario, problem, xyz, cache, _ = setting
    oracle = HoldOracle(problem, cache, xyz, scenario.conflicts, get_lower("highs").load())
    rng = random.Random(8)
    seen = set()
    for _ in range(20):
        plan = random_plan(rng, problem, rng.randint(2, 5), rng.randint(1, 3))
        full = build_holding_problem(problem, plan, cache, xyz, scenario.conflicts)
        free = check_holds(full, np.zeros(full.n_holds))[0]
        holds = oracle(plan)
        best_plan, best = oracle.best_holding
        if free:
            assert holds == {}
            assert best_plan != plan or best is None
        elif holds is not None:
            assert holds and check_holds(full, oracle.holds[plan])[0]
            assert full.plan_holds(oracle.holds[plan]) == holds
            assert best_plan != plan or _rows(best) == _rows(full)
        seen.add(free)
    assert seen == {True, False}


def test_final_solve_gets_the_concurrent_rows_only_when_zero_holds_keep_them(setting):
    """The final lower solve's problem: the concurrent rows of a plan that zero holds keep
    apart (whose optimum is zero holds, as on the whole problem), else the whole
    problem; in grid mode always the whole problem."""
    from mctp.pipeline.oracle import final_holding
    from mctp.solvers.registry import get_lower

    scenario, problem, xyz, cache, _ = setting
    highs = get_lower("highs").load()
    rng = random.Random(9)
    seen = set()
    for _ in range(12):
        plan = random_plan(rng, problem, rng.randint(2, 5), rng.randint(1, 3))
        for rules in (scenario.conflicts, dataclasses.replace(scenario.conflicts,
                                                               mode="grid")):
            full = build_holding_problem(problem, plan, cache, xyz, rules)
            free = check_holds(full, np.zeros(full.n_holds))[0]
            final = final_holding(problem, plan, cache, xyz, rules)
            partial = free and rules.mode == "exact"
            assert final.concurrent_only == partial
            assert _rows(final) <= _rows(full) if partial else _rows(final) == _rows(full)
            if partial:
                result = highs(final, time_limit_s=30)
                assert result.status == "optimal" and not any(result.holds_s)
                assert check_holds(full, np.array(result.holds_s))[0]
            seen.add(partial)
    assert seen == {True, False}
