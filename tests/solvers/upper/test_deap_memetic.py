"""The GA (deap backend): optima on small instances, budget monotonicity, end stations,
fleet-size moves of the memetic step."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from mctp.models.upper import AllocationPlan, UavRoute, evaluate
from mctp.scenario.definition import ObjectiveWeights
from mctp.solvers.registry import get_upper
from mctp.solvers.upper import deap_ga, decoder, local_search
from tests.solvers.upper.test_milp import brute_force, random_problem, solved_case

pytest.importorskip("deap")

solve_deap = get_upper("deap").solve


@pytest.mark.parametrize("k", [0, 1, 2, 3, 6])
def test_deap_reaches_the_brute_force_optimum(k):
    """On tiny instances (recharges, closed tours, other weights) the GA finds the optimum
    that enumeration proves, with a plan the evaluator finds feasible."""
    problem, expected, _ = solved_case(k)
    res = solve_deap(problem, seed=k, params={"generations": 60})
    assert res.evaluation.feasible, res.evaluation.violations
    assert res.objective == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("seed", [11, 12, 13])
def test_deap_finds_the_best_fleet_size(seed):
    """Seven tasks, three stations, q1 making fleet size a real trade-off: the optimum of
    enumeration (any number of drones) is reached."""
    weights = ObjectiveWeights(q1=0.3, q2=1.0, q3=1.0, q4=0.0)
    problem = random_problem(seed, 6, 3, weights=weights)
    expected, _ = brute_force(problem, max_chain=1)
    res = solve_deap(problem, seed=seed, params={"generations": 60})
    assert res.objective == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize(("seed", "n", "m"), [(3, 8, 3), (4, 15, 4)])
def test_more_generations_extend_the_same_search(seed, n, m):
    """Same seed, three times the generations: the longer run's history starts with the
    shorter run's (the same trajectory), and its plan is no worse."""
    problem = random_problem(seed, n, m, tightness=1.6)
    short = solve_deap(problem, seed=seed, params={"generations": 30})
    long = solve_deap(problem, seed=seed, params={"generations": 90})
    assert [h[1:] for h in long.history[:len(short.history)]] == \
        [h[1:] for h in short.history]
    assert long.objective <= short.objective + 1e-12
    assert long.evaluation.feasible


def test_time_limit_stops_the_same_trajectory():
    """A time limit stops the run on the trajectory of the unlimited one."""
    problem = random_problem(5, 15, 4)
    full = solve_deap(problem, seed=2, params={"generations": 60})
    cut = solve_deap(problem, seed=2, time_limit_s=0.05, params={"generations": 60})
    assert [h[1:] for h in cut.history] == [h[1:] for h in full.history[:len(cut.history)]]
    assert cut.objective >= full.objective - 1e-12


def _end_permutation_best(problem, routes):
    """Best F over every permutation of the flyers' end stations (brute force)."""
    starts = [r.start for r in routes]
    best = np.inf
    for perm in itertools.permutations(starts):
        plan = AllocationPlan(tuple(UavRoute(r.start, r.stops, e)
                                    for r, e in zip(routes, perm, strict=True)))
        best = min(best, evaluate(problem, plan).F)
    return best


def test_end_stations_optimise_the_true_objective():
    """Without recharges the decoder's end stations give F no worse than a min-sum
    assignment of the final legs, and with two or three flyers the best over every
    permutation."""
    problem = random_problem(21, 9, 3, weights=ObjectiveWeights(q1=0.0, q2=0.2, q3=1.0, q4=0.0))
    data = deap_ga.DecoderData(problem)
    rng = np.random.default_rng(0)
    m, n = problem.n_stations, problem.n_tasks
    strict = 0
    for _ in range(60):
        order = rng.permutation(n).astype(np.int64)
        alloc = rng.integers(0, m, n).astype(np.int64)
        plan = data.plan(order, alloc)
        f = evaluate(problem, plan).F
        assert f == pytest.approx(data.fitness(order[None], alloc[None])[0], rel=1e-9)
        assert f == pytest.approx(_end_permutation_best(problem, plan.routes), rel=1e-9)
        # the min-sum assignment of the final legs (what the decoder did before)
        routes = plan.routes
        w = problem.weights
        cost = np.array([[w.q2 * problem.distance_m[r.stops[-1], s.start] / problem.distance_scale
                          + w.q3 * problem.time_s[r.stops[-1], s.start] / problem.time_scale
                          for s in routes] for r in routes])
        rows, cols = linear_sum_assignment(cost)
        min_sum = AllocationPlan(tuple(UavRoute(routes[i].start, routes[i].stops,
                                                routes[j].start) for i, j in zip(rows, cols,
                                                                                  strict=True)))
        f_sum = evaluate(problem, min_sum).F
        assert f <= f_sum + 1e-9
        strict += f < f_sum - 1e-9
    assert strict > 0  # the makespan-aware exchange does change some plans


def test_memetic_step_can_empty_a_drone():
    """With drones expensive (q1 = 5) a chromosome spread over three drones is merged by
    the local search into fewer routes (Or-opt empties a route), lowering the decoded F."""
    problem = random_problem(8, 6, 3, weights=ObjectiveWeights(q1=5.0, q2=1.0, q3=1.0, q4=0.0))
    data = deap_ga.DecoderData(problem)
    order = np.arange(6, dtype=np.int64)
    alloc = np.array([0, 1, 2, 0, 1, 2], dtype=np.int64)
    f0 = data.fitness(order[None], alloc[None])[0]
    nb = local_search.granular_neighbours(problem.time_s, 3, 5)
    near = local_search.Neighbours(nb, local_search.station_neighbours(problem.time_s, 3, 3))
    f1 = local_search.improve_chromosome(order, alloc, data.args(), 0, 1, near, False)
    assert len(set(alloc.tolist())) < 3
    assert f1 < f0 - 1.0
    assert f1 == pytest.approx(data.fitness(order[None], alloc[None])[0])


def test_memetic_step_respects_the_fleet_bounds():
    """min_uavs = 3: however costly drones are, the local search keeps three flying."""
    problem = random_problem(8, 6, 3, weights=ObjectiveWeights(q1=5.0, q2=1.0, q3=1.0, q4=0.0),
                             min_uavs=3)
    data = deap_ga.DecoderData(problem)
    order = np.arange(6, dtype=np.int64)
    alloc = np.array([0, 1, 2, 0, 1, 2], dtype=np.int64)
    nb = local_search.granular_neighbours(problem.time_s, 3, 5)
    near = local_search.Neighbours(nb, local_search.station_neighbours(problem.time_s, 3, 3))
    f1 = local_search.improve_chromosome(order, alloc, data.args(), 5, 1, near, False)
    assert sorted(set(alloc.tolist())) == [0, 1, 2]
    assert f1 < decoder.PENALTY


def test_granular_neighbours_are_the_nearest_tasks():
    """Each row lists the k nearest other tasks (by the two-way time), nearest first."""
    problem = random_problem(2, 12, 3)
    nb = local_search.granular_neighbours(problem.time_s, 3, 4)
    t = np.asarray(problem.time_s)[3:, 3:]
    sym = t + t.T
    for a in range(12):
        others = [b for b in np.argsort(sym[a], kind="stable") if b != a][:4]
        assert [v - 3 for v in nb[a]] == others
    assert local_search.granular_neighbours(problem.time_s, 3, 50).shape == (12, 11)
