"""Every upper x lower backend pair (from the registry) gives a plan the validator accepts.

A contract test: parametrised over :data:`mctp.solvers.registry.UPPER_BACKENDS` and
:data:`~mctp.solvers.registry.LOWER_BACKENDS` (plus lower ``none``), so a backend added to
the registry is covered without touching this file. The scenario is paper-virtual cut to
its 6 most central tasks and 3 stations (so the exact ``milp`` finishes) with a 150 m
separation (so that plans conflict and the lower level has work to do).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mctp.bilevel import solve
from mctp.geometry.conflicts import ForbiddenOffsetCache
from mctp.models.lower import build_holding_problem
from mctp.models.schedule import allocation_plan
from mctp.models.upper import AllocationProblem
from mctp.solvers.registry import LOWER_BACKENDS, UPPER_BACKENDS
from mctp.validate import validate

#: Small, fast settings per upper backend (a backend not listed runs on its defaults).
UPPER_PARAMS = {"deap": {"population": 40, "generations": 25}}
TIME_LIMIT_S = 2.0
SEED = 3


@pytest.fixture(scope="module")
def small(virtual_scenario):
    """Paper-virtual cut to its 6 most central tasks and the 3 stations nearest them, with a
    150 m separation (so that the drones' paths cross), and its flight data."""
    from mctp.geometry.flight_data import FlightData
    from mctp.geometry.network import network_for

    v = virtual_scenario
    x0, y0, x1, y1 = v.city.bounds
    tasks_xy = np.array([t.xyz[:2] for t in v.tasks])
    near = np.argsort(np.hypot(*(tasks_xy - [(x0 + x1) / 2, (y0 + y1) / 2]).T))[:6]
    stations_xy = np.array([s.xyz[:2] for s in v.stations])
    nearest = np.argsort(np.hypot(*(stations_xy - tasks_xy[near].mean(axis=0)).T))[:3]
    scenario = dataclasses.replace(
        v, name="matrix", tasks=tuple(v.tasks[k] for k in sorted(near)),
        stations=tuple(v.stations[k] for k in sorted(nearest)),
        conflicts=dataclasses.replace(v.conflicts, separation_m=150.0))
    return scenario, FlightData.compute(scenario, network_for(scenario))


@pytest.fixture(scope="module")
def plans(small):
    """``plans(upper, lower, scenario=None)``: the memoised bilevel solve of that pair."""
    memo: dict = {}

    def get(upper: str, lower: str, scenario=None):
        key = (upper, lower, scenario is not None)
        if key not in memo:
            memo[key] = solve(scenario or small[0], upper=upper, lower=lower, seed=SEED,
                              time_limit_s=TIME_LIMIT_S, params=UPPER_PARAMS.get(upper),
                              flight_data=small[1])
        return memo[key]

    return get


def _skip_unavailable(*backends) -> None:
    for backend in backends:
        status = backend.available()
        if not status:
            pytest.skip(f"{backend.level} backend '{backend.name}' unavailable: {status.reason}")


def _messages(report) -> list[str]:
    return [f"{v.rule}: {v.message}" for v in report.violations]


@pytest.mark.parametrize("upper", sorted(UPPER_BACKENDS))
def test_upper_alone_is_valid_but_for_conflicts(upper, small, plans):
    """Without a lower level only separation and station rules may break, and only when the
    plan has conflicts."""
    _skip_unavailable(UPPER_BACKENDS[upper])
    scenario = small[0]
    schedule = plans(upper, "none")
    assert schedule.stats["feasible"], schedule.stats["violations"]
    report = validate(scenario, schedule)
    if schedule.conflicts["before"] == 0:
        assert report.valid, _messages(report)
    else:
        assert {v.rule for v in report.violations} <= {"separation", "stations"}, \
            _messages(report)


@pytest.mark.parametrize("lower", sorted(LOWER_BACKENDS))
@pytest.mark.parametrize("upper", sorted(UPPER_BACKENDS))
def test_pair_gives_a_valid_plan(upper, lower, small, plans):
    """With a lower level the plan is conflict-free and passes every check."""
    _skip_unavailable(UPPER_BACKENDS[upper], LOWER_BACKENDS[lower])
    scenario = small[0]
    schedule = plans(upper, lower)
    assert schedule.conflicts["after"] == 0, schedule.conflicts
    assert schedule.stats["feasible"], schedule.stats["violations"]
    report = validate(scenario, schedule)
    assert report.valid, _messages(report)


def test_some_plans_had_conflicts(plans):
    """The scenario is hard enough: some upper plans conflict before holding, and some
    lower levels hold drones to remove conflicts."""
    before = {name: plans(name, "none").conflicts["before"]
              for name, backend in UPPER_BACKENDS.items() if backend.available()}
    if not before:
        pytest.skip("no upper backend available")
    assert any(count > 0 for count in before.values()), before
    held = {(u, low): plans(u, low).objective["f4_hold_s"]
            for u, ub in UPPER_BACKENDS.items() if ub.available()
            for low, lb in LOWER_BACKENDS.items() if lb.available()}
    assert any(hold > 0 for hold in held.values()), held


def test_grid_mode_holds_are_whole_steps(small, plans):
    """Grid mode: departures are whole dt_s steps, and so is every hold less its rounding."""
    upper = "deap" if UPPER_BACKENDS["deap"].available() else next(
        (n for n, b in UPPER_BACKENDS.items() if b.available()), None)
    lower = next((n for n, b in LOWER_BACKENDS.items() if b.available()), None)
    if upper is None or lower is None:
        pytest.skip("no upper or no lower backend available")
    scenario, data = small
    grid = dataclasses.replace(scenario, conflicts=dataclasses.replace(
        scenario.conflicts, mode="grid"))
    dt = grid.conflicts.dt_s
    schedule = plans(upper, lower, grid)
    assert schedule.conflicts["grid_after"] == 0, schedule.conflicts
    departs = np.array([v.depart_s for u in schedule.uavs for v in u.visits
                        if v.depart_s is not None])
    np.testing.assert_allclose(departs / dt, np.rint(departs / dt), atol=1e-6)
    # the holds are whole steps plus the rounding of flight and work times up to steps
    problem = AllocationProblem.from_flight_data(grid, data)
    plan = allocation_plan(schedule, problem)
    holding = build_holding_problem(problem, plan, ForbiddenOffsetCache(
        lambda key: data.leg(*key)), np.array([t.xyz for t in grid.terminals]), grid.conflicts)
    assert holding.mode == "grid"
    steps = []
    for (r, pos), offset in zip(holding.hold_owner, holding.hold_offset_s, strict=True):
        steps.append((schedule.uavs[r].visits[pos + 1].hold_s - offset) / dt)
    steps = np.array(steps)
    assert (steps > -1e-6).all()
    np.testing.assert_allclose(steps, np.rint(steps), atol=1e-6)
    report = validate(grid, schedule)
    # the grid misses some exact conflicts, so only separation and stations may break
    assert {v.rule for v in report.violations} <= {"separation", "stations"}, _messages(report)
