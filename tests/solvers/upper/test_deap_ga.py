"""The GA (deap): its decoder, against brute force, recharging, determinism, q1."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from mctp.errors import InputError
from mctp.models.upper import AllocationPlan, AllocationProblem, UavRoute, evaluate
from mctp.scenario.definition import ObjectiveWeights
from mctp.solvers.registry import get_upper
from mctp.solvers.upper import decoder
from tests.models.test_upper import brute_force, random_problem

solve_deap = get_upper("deap").solve


def test_hungarian_matches_scipy():
    """The decoder's assignment equals scipy's optimum on random matrices."""
    rng = np.random.default_rng(0)
    for size in (1, 2, 3, 5, 8, 12):
        cost = rng.uniform(0, 10, (size, size))
        match = decoder._hungarian(cost)
        rows, cols = linear_sum_assignment(cost)
        assert cost[np.arange(size), match].sum() == pytest.approx(cost[rows, cols].sum())
        assert sorted(match.tolist()) == list(range(size))


@pytest.mark.parametrize("seed", range(4))
def test_deap_never_beats_brute_force(seed):
    """On 5-task instances the GA's plan is feasible and not better than the optimum."""
    problem = random_problem(seed, 2, 5, weights=ObjectiveWeights(0.2, 1.0, 1.0, 0.0))
    best = brute_force(problem)
    result = solve_deap(problem, seed=seed, params={"population": 60, "generations": 60})
    assert result.evaluation.feasible, result.evaluation.violations
    assert result.objective >= best - 1e-9
    assert result.objective <= best * 1.05


def test_recharge_stops_inserted():
    """Tasks that no single sortie can hold yield recharge stops, each sortie in endurance."""
    problem = random_problem(3, 3, 12)
    plan = AllocationPlan((UavRoute(0, tuple(range(3, 15)), 0),))
    one_sortie = evaluate(problem, plan).sorties_s[0][0]
    tight = dataclasses.replace(problem, endurance_s=one_sortie / 3,
                                weights=ObjectiveWeights(q1=5.0))
    result = solve_deap(tight, seed=1, params={"population": 80, "generations": 80})
    ev = result.evaluation
    assert ev.feasible, ev.violations
    assert any(v < 3 for r in result.plan.routes for v in r.stops)
    assert all(s <= tight.endurance_s + 1e-6 for route in ev.sorties_s for s in route)


def test_same_seed_same_plan():
    """A fixed seed gives the same plan twice."""
    problem = random_problem(5, 3, 10)
    a = solve_deap(problem, seed=7, params={"population": 40, "generations": 30})
    b = solve_deap(problem, seed=7, params={"population": 40, "generations": 30})
    assert a.plan == b.plan and a.objective == b.objective


def test_q1_changes_fleet_size(virtual_scenario, virtual_flight_data):
    """On paper-virtual, q1 = 0.05 flies more drones than q1 = 0.5 (paper: 8 vs 5)."""
    fleets = {}
    for q1 in (0.05, 0.5):
        weights = dataclasses.replace(virtual_scenario.objective, q1=q1)
        problem = AllocationProblem.from_flight_data(
            dataclasses.replace(virtual_scenario, objective=weights), virtual_flight_data)
        result = solve_deap(problem, seed=1)
        assert result.evaluation.feasible
        fleets[q1] = result.evaluation.f1_uavs
    assert fleets[0.05] > fleets[0.5] + 1, fleets


@pytest.mark.parametrize("seed", range(3))
def test_decoder_above_the_all_pairs_exchange_agrees_with_the_evaluator(seed):
    """With more flying drones than the decoder's all-pairs end exchange handles (only
    exchanges with the longest drone), its F is still the evaluator's, on a valid plan."""
    from mctp.solvers.upper import deap_ga

    m, n = decoder.EXCHANGE_ALL_PAIRS + 8, 80
    problem = random_problem(seed, m, n)
    data = deap_ga.DecoderData(problem)
    rng = np.random.default_rng(seed)
    order = rng.permutation(n).astype(np.int64)
    alloc = np.concatenate([np.arange(m), rng.integers(0, m, n - m)]).astype(np.int64)
    plan = data.plan(order, alloc)
    assert len(plan.routes) == m
    ev = evaluate(problem, plan)
    assert ev.feasible
    assert data.fitness(order[None], alloc[None])[0] == pytest.approx(ev.F, rel=1e-9)


def test_renumbered_tasks_map_back_to_the_problem():
    """Above LOCALITY_TASKS the GA works on renumbered tasks: a decoded chromosome's F is
    the evaluator's F of the plan it maps back to, on the problem's own numbering."""
    from mctp.solvers.upper import deap_ga
    from mctp.solvers.upper.locality import LOCALITY_TASKS, locality_order

    m, n = 5, LOCALITY_TASKS + 20
    problem = random_problem(4, m, n)
    order = locality_order(problem.time_s, m)
    assert sorted(order.tolist()) == list(range(n)) and (order != np.arange(n)).any()
    assert (locality_order(problem.time_s[:m + 30, :m + 30], m) == np.arange(30)).all()
    data = deap_ga.DecoderData(problem)
    rng = np.random.default_rng(4)
    chrom = rng.permutation(n).astype(np.int64), rng.integers(0, m, n).astype(np.int64)
    ev = evaluate(problem, data.plan(*chrom))
    assert ev.feasible
    assert data.fitness(chrom[0][None], chrom[1][None])[0] == pytest.approx(ev.F, rel=1e-9)


@pytest.mark.parametrize("tasks", [30, 120])
def test_same_plan_with_one_or_two_search_threads(tasks):
    """The generation's local searches on two threads give the one-thread run's plan and
    history (paper crossover at 30 tasks, route exchange and granular search at 120)."""
    problem = random_problem(11, 6, tasks)
    params = {"population": 12, "generations": 4}
    one = solve_deap(problem, seed=3, params={**params, "workers": 1})
    two = solve_deap(problem, seed=3, params={**params, "workers": 2})
    auto = solve_deap(problem, seed=3, params=params)  # the default: two threads at 120
    for other in (two, auto):
        assert one.plan == other.plan
        assert one.objective == other.objective
        assert [h[1:] for h in one.history] == [h[1:] for h in other.history]


def test_search_workers_default_by_size_and_cores(monkeypatch):
    """None: one thread up to THREADS_FROM_TASKS tasks, above two if two cores are
    usable (one on a one-core machine); an explicit number wins."""
    from mctp.solvers.upper import deap_ga

    size = deap_ga.THREADS_FROM_TASKS
    monkeypatch.setattr(deap_ga, "_usable_cores", lambda: 8)
    assert deap_ga.search_workers(None, size) == 1
    assert deap_ga.search_workers(None, size + 1) == 2
    assert deap_ga.search_workers(3, 10) == 3
    assert deap_ga.search_workers(1, 1000) == 1
    monkeypatch.setattr(deap_ga, "_usable_cores", lambda: 1)
    assert deap_ga.search_workers(None, 1000) == 1
    assert deap_ga.DeapConfig().workers is None


def test_workers_must_be_positive():
    with pytest.raises(InputError, match="workers"):
        solve_deap(random_problem(1, 2, 4), seed=0, params={"workers": 0, "generations": 1})
    with pytest.raises(InputError, match="workers"):
        solve_deap(random_problem(1, 2, 4), seed=0, params={"workers": 1.5, "generations": 1})
    with pytest.raises(InputError, match="workers"):
        solve_deap(random_problem(1, 2, 4), seed=0, params={"workers": "auto", "generations": 1})
    from mctp.solvers.upper import deap_ga

    for bad in (0, -2, True, 2.0):
        with pytest.raises(InputError, match="workers"):
            deap_ga.search_workers(bad, 500)
