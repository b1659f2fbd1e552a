"""Route exchange (the GA's crossover from 101 to 200 tasks): the child keeps routes whole."""

from __future__ import annotations

import numpy as np
import pytest

from mctp.models.upper import evaluate
from mctp.solvers.registry import get_upper
from mctp.solvers.upper import deap_ga, local_search
from mctp.solvers.upper.route_crossover import route_exchange
from tests.models.test_upper import random_problem


def _routes(order, alloc, m):
    """Each drone's tasks in sequence order."""
    out = [[] for _ in range(m)]
    for task, drone in zip(order.tolist(), alloc.tolist(), strict=True):
        out[drone].append(task)
    return out


def _parents(seed, m, n):
    rng = np.random.default_rng(seed)
    a = rng.permutation(n).astype(np.int64), rng.integers(0, m - 1, n).astype(np.int64)
    b = rng.permutation(n).astype(np.int64), rng.integers(1, m, n).astype(np.int64)
    return a, b


def _child(problem, a, b, take):
    m = problem.n_stations
    nb = local_search.granular_neighbours(problem.time_s, m, 5)
    legs = local_search.Legs(problem.time_s, problem.distance_m, problem.work_s, m)
    return route_exchange(a, b, take, legs, 1e-3, 1e-2, nb)


@pytest.mark.parametrize("seed", range(4))
def test_child_takes_bs_routes_and_keeps_the_rest_of_as(seed):
    """The drones taken fly B's routes; every other drone flies A's route in A's order with
    at most the unserved tasks inserted; every task is served exactly once."""
    m, n = 5, 30
    problem = random_problem(seed, m, n)
    a, b = _parents(seed, m, n)
    take = np.zeros(m, dtype=np.bool_)
    take[[1, 3]] = True
    order, alloc = _child(problem, a, b, take)
    assert sorted(order.tolist()) == list(range(n))
    child, ra, rb = _routes(order, alloc, m), _routes(*a, m), _routes(*b, m)
    imported = {t for d in (1, 3) for t in rb[d]}
    for d in range(m):
        if take[d]:
            # B's route, possibly with displaced tasks inserted; B's order kept
            assert [t for t in child[d] if t in set(rb[d])] == rb[d]
        else:
            kept = [t for t in ra[d] if t not in imported]
            assert [t for t in child[d] if t in set(kept)] == kept
    # the inserted tasks are exactly those A's taken drones held and B's did not
    displaced = {t for d in (1, 3) for t in ra[d]} - imported
    placed = {t for d in range(m) for t in child[d]
              if t not in imported and not (not take[d] and t in set(ra[d]))}
    assert placed == displaced


def test_nothing_taken_is_parent_a_and_everything_taken_is_parent_b():
    """No drone taken: the child is A's routes; every drone taken: B's."""
    m, n = 4, 25
    problem = random_problem(7, m, n)
    a, b = _parents(7, m, n)
    none = _child(problem, a, b, np.zeros(m, dtype=np.bool_))
    assert _routes(*none, m) == _routes(*a, m)
    every = _child(problem, a, b, np.ones(m, dtype=np.bool_))
    assert _routes(*every, m) == _routes(*b, m)


def test_route_exchange_ga_is_deterministic_and_valid():
    """With ``crossover=routes`` the GA's plan is valid (the evaluator agrees with its F)
    and the same seed gives the same plan."""
    problem = random_problem(3, 4, 40)
    solve = get_upper("deap").solve
    params = {"crossover": "routes", "population": 20, "generations": 15}
    r1 = solve(problem, seed=5, params=params)
    r2 = solve(problem, seed=5, params=params)
    assert r1.plan == r2.plan
    ev = evaluate(problem, r1.plan)
    assert ev.feasible and r1.objective == pytest.approx(ev.F, rel=1e-9)
    with pytest.raises(Exception, match="crossover must be"):
        deap_ga.solve(problem, deap_ga.DeapConfig(crossover="ox", generations=1))
