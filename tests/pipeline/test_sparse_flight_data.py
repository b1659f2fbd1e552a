"""Sparse flight data: which legs are built, estimates, workers, and the re-evaluation."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mctp.geometry.legs.sparse_legs import legs_to_build
from mctp.models.upper import AllocationPlan, AllocationProblem, UavRoute, evaluate
from mctp.pipeline.bilevel import solve
from mctp.pipeline.built_legs import on_built_legs, plan_legs
from mctp.pipeline.geometry import flight_data_for
from mctp.plans.validate import validate


@pytest.fixture(scope="module")
def sparse(virtual_scenario, virtual_network):
    """Paper-virtual with only each terminal's 3 nearest legs (and the stations') built."""
    return flight_data_for(virtual_scenario, virtual_network, nearest=3, workers=1)


def test_built_legs_are_the_nearest_and_the_stations():
    """Every terminal's nearest legs, both ways, and all station legs are built."""
    rng = np.random.default_rng(1)
    route = rng.uniform(10.0, 100.0, (12, 12))
    np.fill_diagonal(route, 0.0)
    build, sample = legs_to_build(route, 2, 3, calibration_legs=5)
    assert not build.diagonal().any()
    assert build[:2, 2:].all() and build[2:, :2].all()
    for k in range(12):
        order = [j for j in np.argsort(route[k]) if j != k][:3]
        assert build[k, order].all() and build[order, k].all()
    assert len(sample) == 5 and build.flat[sample].all()
    dense, _ = legs_to_build(route, 2, None)
    assert dense.sum() == 12 * 11


def test_each_task_gets_its_nearest_stations_both_ways():
    """With station_nearest, a task's legs to and from its nearest stations are built."""
    rng = np.random.default_rng(3)
    route = rng.uniform(10.0, 100.0, (14, 14))
    np.fill_diagonal(route, 0.0)
    route[0, 5] = np.inf  # beyond 0's ball: built only if 5 asks for it
    build, _ = legs_to_build(route, 4, 2, station_nearest=1, calibration_legs=0)
    for task in range(4, 14):
        nearest = int(np.argmin(route[task, :4]))
        assert build[task, nearest] and build[nearest, task]
    assert not build[:4, 4:].all()  # not every station leg
    assert build.sum() < legs_to_build(route, 4, 2, calibration_legs=0)[0].sum()


def test_sparse_entries_are_built_or_estimated(virtual_flight_data, sparse):
    """Built entries equal the dense ones exactly; estimates are close to the built legs."""
    dense = virtual_flight_data
    est = sparse.estimated
    assert est is not None and sparse.n_estimated == int(est.sum()) > 0
    built = ~est & ~np.eye(sparse.n_terminals, dtype=bool)
    assert np.array_equal(sparse.time_s[built], dense.time_s[built])
    assert np.array_equal(sparse.distance_m[built], dense.distance_m[built])
    rel = np.abs(sparse.time_s[est] - dense.time_s[est]) / dense.time_s[est]
    assert np.median(rel) < 0.03
    assert sparse.estimate["calibration_legs"] > 0
    # an estimated leg is built on demand, and equals the dense one
    k, j = map(int, np.argwhere(est)[0])
    assert sparse.leg(k, j).duration_s == dense.time_s[k, j]
    updated = sparse.with_built([(k, j)])
    assert not updated.is_estimated(k, j) and sparse.is_estimated(k, j)
    assert updated.time_s[k, j] == dense.time_s[k, j]
    assert updated.n_estimated == sparse.n_estimated - 1


def test_one_or_two_workers_build_the_same_legs(virtual_scenario, virtual_network, sparse):
    """Legs built on two processes are the same as on one."""
    from mctp.support.process_pool import fork_pool_allowed

    assert fork_pool_allowed()  # else both runs would be serial
    two = flight_data_for(virtual_scenario, virtual_network, nearest=3, workers=2)
    assert np.array_equal(two.time_s, sparse.time_s)
    assert np.array_equal(two.distance_m, sparse.distance_m)
    assert np.array_equal(two.estimated, sparse.estimated)
    assert np.array_equal(two.routes.source_limit_s, sparse.routes.source_limit_s)
    assert np.array_equal(two.route_time_s, sparse.route_time_s)
    assert two.built_pairs() and set(two.built_pairs()) <= set(sparse.built_pairs())
    for k, j in two.built_pairs():
        assert np.array_equal(two.leg(k, j).xyz_m, sparse.leg(k, j).xyz_m)


def test_plan_on_estimated_legs_is_rescored_on_built_ones(virtual_scenario, sparse):
    """A plan through estimated legs is scored on its built legs (the validator agrees)."""
    problem = AllocationProblem.from_flight_data(virtual_scenario, sparse)
    m, n = problem.n_stations, problem.n_tasks
    order = np.random.default_rng(2).permutation(np.arange(m, m + n))[:4]
    plan = AllocationPlan((UavRoute(0, tuple(int(v) for v in order), 0),))
    started = sum(sparse.is_estimated(k, j) for k, j in set(plan_legs(plan)))
    assert started > 0
    rescored, data, count = on_built_legs(problem, plan, sparse)
    assert count == started
    assert not any(data.is_estimated(k, j) for k, j in plan_legs(plan))
    length = sum(sparse.leg(k, j).length_m for k, j in plan_legs(plan))
    assert evaluate(rescored, plan).f2_distance_m == pytest.approx(length, rel=1e-12)
    assert evaluate(problem, plan).f2_distance_m != pytest.approx(length, rel=1e-9)


def test_solve_on_sparse_data_reports_the_validators_objective(virtual_scenario, sparse):
    """solve re-evaluates its plan on built legs: the validator finds its objective right."""
    scenario = dataclasses.replace(virtual_scenario, objective=dataclasses.replace(
        virtual_scenario.objective, q1=50.0))
    schedule = solve(scenario, "deap", seed=2, params={"generations": 20}, flight_data=sparse)
    assert schedule.stats["final_legs_estimated"] > 0
    assert schedule.stats["legs_built"] >= sparse.n_terminals * 3
    report = validate(scenario, schedule)
    assert [v.message for v in report.violations if v.rule == "objective"] == []


def test_same_seed_same_plan_on_one_worker_or_two(virtual_scenario, virtual_network,
                                                  monkeypatch):
    """End to end on sparse data: legs, on-demand legs and plan agree for 1 and 2 workers."""
    import mctp.geometry.legs.flight_data as flight_data

    scenario = dataclasses.replace(virtual_scenario, objective=dataclasses.replace(
        virtual_scenario.objective, q1=50.0))
    plans = []
    for workers in (1, 2):
        # two workers: the bulk legs and every on-demand batch on the pool
        monkeypatch.setattr(flight_data, "PARALLEL_ON_DEMAND_LEGS", 1 if workers == 2 else 10**9)
        data = flight_data_for(scenario, virtual_network, nearest=3, station_nearest=2,
                                  workers=workers)
        schedule = solve(scenario, "deap", "highs", seed=4, flight_data=data,
                         params={"generations": 8, "population": 16})
        assert schedule.stats["final_legs_estimated"] > 0
        plans.append(schedule)
    one, two = plans
    assert one.objective == two.objective
    assert [[(v.node, v.hold_s, v.depart_s) for v in u.visits] for u in one.uavs] == \
        [[(v.node, v.hold_s, v.depart_s) for v in u.visits] for u in two.uavs]
    for a, b in zip(one.uavs, two.uavs, strict=True):
        assert np.array_equal(a.trajectory.xyz_m, b.trajectory.xyz_m)
    assert validate(scenario, two).valid
