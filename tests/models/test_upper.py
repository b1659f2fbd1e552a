"""The upper level's model: the evaluator by hand, its violations, endurance and recharge."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from mctp.models.upper import AllocationPlan, AllocationProblem, UavRoute, evaluate
from mctp.scenario.definition import ObjectiveWeights


def random_problem(seed: int, m: int, n: int, endurance: float = math.inf,
                   weights: ObjectiveWeights | None = None) -> AllocationProblem:
    """Stations and tasks at random points; time = distance / 10."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 1000, (m + n, 2))
    d = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    return AllocationProblem(tuple(f"s{k}" for k in range(m)), tuple(f"i{k}" for k in range(n)),
                             d, d / 10.0, rng.uniform(0, 30, n), endurance_s=endurance,
                             swap_s=20.0, weights=weights or ObjectiveWeights())


def brute_force(problem: AllocationProblem) -> float:
    """Best F over every allocation, order and end permutation (no recharging)."""
    m, n = problem.n_stations, problem.n_tasks
    best = math.inf
    for alloc in itertools.product(range(m), repeat=n):
        groups = [[m + j for j in range(n) if alloc[j] == d] for d in range(m)]
        flyers = [d for d in range(m) if groups[d]]
        for orders in itertools.product(*[itertools.permutations(groups[d]) for d in flyers]):
            for ends in itertools.permutations(flyers):
                plan = AllocationPlan(tuple(UavRoute(d, o, e) for d, o, e
                                            in zip(flyers, orders, ends, strict=True)))
                ev = evaluate(problem, plan)
                if ev.feasible:
                    best = min(best, ev.F)
    return best


def test_evaluator_by_hand():
    """f1..f4 and F of a two-drone plan match a hand computation."""
    problem = random_problem(0, 2, 3)
    m, t, d, w = 2, problem.time_s, problem.distance_m, problem.work_s
    plan = AllocationPlan((UavRoute(0, (2, 3), 1), UavRoute(1, (4,), 0)))
    ev = evaluate(problem, plan)
    assert ev.feasible, ev.violations
    t0 = t[0, 2] + w[0] + t[2, 3] + w[1] + t[3, 1]
    t1 = t[1, 4] + w[2] + t[4, 0]
    assert ev.f1_uavs == 2
    assert ev.f2_distance_m == pytest.approx(d[0, 2] + d[2, 3] + d[3, 1] + d[1, 4] + d[4, 0])
    assert ev.f3_makespan_s == pytest.approx(max(t0, t1))
    assert pytest.approx(problem.objective(2, ev.f2_distance_m, max(t0, t1), 0.0)) == ev.F
    assert m == problem.n_stations


@pytest.mark.parametrize(("plan", "message"), [
    (AllocationPlan((UavRoute(0, (2, 3, 4), 1),)), "end stations must be distinct"),
    (AllocationPlan((UavRoute(0, (2, 3), 0),)), "task 'i2' served 0 times"),
    (AllocationPlan((UavRoute(0, (2, 3, 3, 4), 0),)), "task 'i1' served 2 times"),
    (AllocationPlan((UavRoute(0, (2, 3), 0), UavRoute(0, (4,), 1))), "same station"),
])
def test_evaluator_violations(plan, message):
    """Broken plans are infeasible with the violation named."""
    ev = evaluate(random_problem(0, 2, 3), plan)
    assert not ev.feasible
    assert any(message in v for v in ev.violations), ev.violations


def test_evaluator_endurance_and_recharge():
    """A sortie over the endurance is flagged; a recharge stop splits it."""
    base = random_problem(1, 2, 3)
    plan = AllocationPlan((UavRoute(0, (2, 3, 4), 0),))
    long = evaluate(base, plan).sorties_s[0][0]
    tight = dataclasses.replace(base, endurance_s=long * 0.7)
    assert any("over the endurance" in v for v in evaluate(tight, plan).violations)
    split = AllocationPlan((UavRoute(0, (2, 1, 3, 4), 0),))
    ev = evaluate(dataclasses.replace(base, endurance_s=1e9), split)
    assert len(ev.sorties_s[0]) == 2
    assert ev.f3_makespan_s == pytest.approx(sum(ev.sorties_s[0]) + base.swap_s)
