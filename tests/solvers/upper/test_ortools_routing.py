"""The OR-Tools routing backend of the upper level: feasibility, quality, recharges, limits."""

from __future__ import annotations

import math
import time
from importlib.util import find_spec

import numpy as np
import pytest

from mctp.errors import InputError
from mctp.models.tsplib import TsplibInstance, tsplib_problem
from mctp.models.upper import AllocationProblem
from mctp.scenario.definition import ObjectiveWeights
from mctp.solvers.registry import get_upper
from tests.solvers.upper.test_milp import brute_force, random_problem

pytest.importorskip("ortools")

from mctp.solvers.upper import ortools_routing  # noqa: E402

needs_highs = pytest.mark.skipif(find_spec("pyomo") is None or find_spec("highspy") is None,
                                 reason="pyomo and highspy are needed for the MILP")

TINY = [
    # seed, tasks, stations, endurance tightness, other problem options
    (0, 5, 2, None, {}),
    (1, 5, 3, 1.3, {}),
    (2, 6, 2, 1.15, {}),
    (4, 5, 2, 1.6, {"closed": True}),
    (6, 5, 3, 1.2, {"weights": ObjectiveWeights(q1=1.0, q2=1.0, q3=1.0, q4=0.0)}),
    (8, 5, 3, 1.3, {"max_uavs": 1, "swap_s": 0.0}),
]


@pytest.mark.parametrize(("seed", "n", "m", "tight", "options"), TINY)
def test_ortools_feasible_and_not_below_brute_force(seed, n, m, tight, options):
    """On tiny instances the plan is feasible and F is no better than the true optimum."""
    problem = random_problem(seed, n, m, tightness=tight, **options)
    optimum, _ = brute_force(problem, max_chain=None)  # any recharge chain: a true bound
    res = get_upper("ortools").solve(problem, time_limit_s=0.5)
    assert res.evaluation.feasible, res.evaluation.violations
    assert res.objective >= optimum - 1e-9
    assert res.objective <= 1.15 * optimum  # and not far off


@needs_highs
def test_ortools_reaches_milp_optimum_on_most_seeds():
    """On random 8-task instances the search finds the MILP's proven optimum on most seeds."""
    reached = 0
    seeds = range(200, 205)
    for seed in seeds:
        problem = random_problem(seed, 8, 2)
        exact = get_upper("milp").solve(problem, time_limit_s=30, params={"mip_gap": 1e-6})
        assert exact.status == "optimal"
        res = get_upper("ortools").solve(problem, time_limit_s=0.8)
        assert res.evaluation.feasible
        assert res.objective >= exact.objective * (1 - 2e-6)
        reached += res.objective <= exact.objective * (1 + 2e-6)
    assert reached >= 4


def _ring_problem(n_stations: int = 1) -> AllocationProblem:
    """Six tasks on a 300 m ring round station 0 (far stations beside it), 40 s of work each.

    A single sortie over all of them would take about 450 s; the endurance is 200 s.
    """
    angles = np.linspace(0.0, 2 * math.pi, 6, endpoint=False)
    stations = [(0.0, 0.0)] + [(3000.0 * (k + 1), 0.0) for k in range(n_stations - 1)]
    xy = np.array(stations + [(300 * math.cos(a), 300 * math.sin(a)) for a in angles])
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    return AllocationProblem(
        station_ids=tuple(f"s{k}" for k in range(n_stations)),
        task_ids=tuple(f"t{k}" for k in range(6)), distance_m=dist, time_s=dist / 10.0,
        work_s=np.full(6, 40.0), endurance_s=200.0, swap_s=60.0, max_uavs=1)


@pytest.mark.parametrize("n_stations", [1, 2])
def test_ortools_inserts_recharge_stops(n_stations):
    """Tasks that no single sortie can serve get swaps, and every sortie fits the endurance."""
    problem = _ring_problem(n_stations)
    res = get_upper("ortools").solve(problem, time_limit_s=1.0)
    ev = res.evaluation
    assert ev.feasible, ev.violations
    (route,) = res.plan.routes
    assert sum(s < n_stations for s in route.stops) >= 2
    assert len(ev.sorties_s[0]) >= 3
    assert max(ev.sorties_s[0]) <= problem.endurance_s + 1e-6
    optimum, _ = brute_force(problem, max_chain=None)
    assert res.objective == pytest.approx(optimum, rel=1e-6)


def test_ortools_without_recharge_copies_cannot_serve_the_ring():
    """With no recharge copies the ring has no plan (the swaps are really needed)."""
    res = get_upper("ortools").solve(_ring_problem(), time_limit_s=0.5,
                                params={"recharge_copies": 0})
    assert res.plan is None
    assert res.status in ("infeasible", "error")


@pytest.mark.parametrize("objective", ["minsum", "minmax"])
def test_ortools_closed_tours_from_depot_copies(objective):
    """TSPLIB-like: m copies of one depot, closed tours, matching enumeration on 6 cities."""
    rng = np.random.default_rng(3)
    instance = TsplibInstance("rand7", rng.uniform(0, 100, (7, 2)))
    problem = tsplib_problem(instance, uavs=2, objective=objective, distances="euclidean")
    res = get_upper("ortools").solve(problem, time_limit_s=1.0)
    assert res.evaluation.feasible, res.evaluation.violations
    assert all(r.start == r.end for r in res.plan.routes)
    if objective == "minmax":
        assert len(res.plan.routes) == 2
    optimum, _ = brute_force(problem, max_chain=None)
    assert res.objective == pytest.approx(optimum, rel=1e-6)


def test_ortools_closed_tours_larger_tsplib():
    """A 30-city, 4-drone min-max instance gives four feasible closed tours."""
    rng = np.random.default_rng(5)
    instance = TsplibInstance("rand31", rng.uniform(0, 1000, (31, 2)))
    problem = tsplib_problem(instance, uavs=4, objective="minmax", distances="tsplib")
    res = get_upper("ortools").solve(problem, time_limit_s=2.0)
    assert res.evaluation.feasible, res.evaluation.violations
    assert len(res.plan.routes) == 4
    assert all(r.start == r.end and r.start < 4 for r in res.plan.routes)


def test_ortools_min_uavs_makes_every_drone_fly():
    """min_uavs = m forces every drone to fly even when one drone would be cheaper."""
    weights = ObjectiveWeights(q1=5.0, q2=1.0, q3=0.0, q4=0.0)
    free = get_upper("ortools").solve(random_problem(3, 6, 3, weights=weights), time_limit_s=0.5)
    assert free.evaluation.f1_uavs == 1
    forced = get_upper("ortools").solve(random_problem(3, 6, 3, weights=weights, min_uavs=3),
                                   time_limit_s=0.5)
    assert forced.evaluation.feasible
    assert forced.evaluation.f1_uavs == 3


def test_ortools_time_limit_is_honoured():
    """A 60-task instance returns within its limit (plus a second) with a feasible plan."""
    problem = random_problem(9, 60, 5, tightness=2.0)
    t0 = time.perf_counter()
    res = get_upper("ortools").solve(problem, time_limit_s=2.0)
    assert time.perf_counter() - t0 < 2.0 + 1.0
    assert res.status in ("timeout", "feasible")
    assert res.evaluation.feasible, res.evaluation.violations
    times = [h[0] for h in res.history]
    values = [h[2] for h in res.history]
    assert times == sorted(times) and values == sorted(values, reverse=True)
    assert res.history[-1][2] == pytest.approx(res.objective, rel=1e-4)


def test_ortools_unservable_task_is_infeasible():
    """A task that no sortie can reach is reported infeasible without a plan."""
    res = get_upper("ortools").solve(random_problem(0, 4, 2, tightness=0.9), time_limit_s=0.5)
    assert res.status == "infeasible"
    assert res.plan is None


def test_ortools_rejects_unknown_parameters():
    """Unknown params and strategy names are refused, naming what is valid."""
    problem = random_problem(0, 3, 2)
    with pytest.raises(InputError, match="unknown parameter 'speed'.*first_solution"):
        get_upper("ortools").solve(problem, params={"speed": 1})
    with pytest.raises(InputError, match="'metaheuristic' must be one of.*TABU_SEARCH"):
        get_upper("ortools").solve(problem, params={"metaheuristic": "annealing"})


def test_ortools_other_strategies_work():
    """Other first-solution strategies and metaheuristics give feasible plans."""
    problem = random_problem(1, 5, 3, tightness=1.3)
    res = get_upper("ortools").solve(problem, time_limit_s=0.5, params={
        "first_solution": "savings", "metaheuristic": "TABU_SEARCH", "solution_limit": 50})
    assert res.evaluation.feasible
    assert res.status in ("feasible", "timeout")


def test_ortools_is_registered():
    """The registry's 'ortools' backend is this module's solve."""
    assert get_upper("ortools").entry() is ortools_routing.solve
