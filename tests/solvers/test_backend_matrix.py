"""Every upper x lower backend pair (from the registry) gives a plan the validator accepts.

A contract test over :data:`mctp.solvers.registry.UPPER_BACKENDS` and
:data:`~mctp.solvers.registry.LOWER_BACKENDS` (plus lower ``none``) as they are when the
tests run (not when they are collected), so a backend added to the registry, even by
another test, is covered without touching this file. The scenario is paper-virtual cut to
its 6 most central tasks and 3 stations (so the exact ``milp`` finishes) with a 150 m
separation (so that plans conflict and the lower level has work to do); it and the
memoised solves are the ``small`` and ``plans`` fixtures of ``tests/conftest.py``.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mctp.geometry.conflicts.offsets import ForbiddenOffsetCache
from mctp.models.lower import build_holding_problem
from mctp.models.upper import AllocationProblem
from mctp.plans.schedule import allocation_plan
from mctp.plans.validate import validate
from mctp.solvers import registry


def upper_names() -> list[str]:
    """The upper backends registered now."""
    return sorted(registry.UPPER_BACKENDS)


def lower_names() -> list[str]:
    """The lower backends registered now."""
    return sorted(registry.LOWER_BACKENDS)


def _unavailable(*names_levels) -> str | None:
    """Why one of the ``(level, name)`` backends cannot run here (``None``: all can)."""
    for level, name in names_levels:
        backend = (registry.get_upper if level == "upper" else registry.get_lower)(name)
        status = backend.available()
        if not status:
            return f"{level} backend '{name}' unavailable: {status.reason}"
    return None


def _messages(report) -> list[str]:
    return [f"{v.rule}: {v.message}" for v in report.violations]


def check_upper_alone(upper: str, small, plans) -> None:
    """Without a lower level only separation and station rules may break, and only when
    the plan has conflicts."""
    scenario = small[0]
    schedule = plans(upper, "none")
    assert schedule.stats["feasible"], (upper, schedule.stats["violations"])
    report = validate(scenario, schedule)
    if schedule.conflicts["before"] == 0:
        assert report.valid, (upper, _messages(report))
    else:
        assert {v.rule for v in report.violations} <= {"separation", "stations"}, \
            (upper, _messages(report))


def check_pair(upper: str, lower: str, small, plans) -> None:
    """With a lower level the plan is conflict-free and passes every check."""
    scenario = small[0]
    schedule = plans(upper, lower)
    assert schedule.conflicts["after"] == 0, (upper, lower, schedule.conflicts)
    assert schedule.stats["feasible"], (upper, lower, schedule.stats["violations"])
    report = validate(scenario, schedule)
    assert report.valid, (upper, lower, _messages(report))


def _over(pairs, check) -> None:
    """Run ``check`` on every pair that can run here; skip when none can."""
    ran = 0
    for names in pairs:
        if _unavailable(*names) is None:
            check(*(name for _, name in names))
            ran += 1
    if not ran:
        pytest.skip("no backend available")


def test_upper_alone_is_valid_but_for_conflicts(small, plans):
    """Every upper backend registered now, alone."""
    _over([(("upper", u),) for u in upper_names()],
          lambda u: check_upper_alone(u, small, plans))


def test_pair_gives_a_valid_plan(small, plans):
    """Every upper x lower pair registered now."""
    _over([(("upper", u), ("lower", low)) for u in upper_names() for low in lower_names()],
          lambda u, low: check_pair(u, low, small, plans))


def test_some_plans_had_conflicts(plans):
    """The scenario is hard enough: some upper plans conflict before holding, and some
    lower levels hold drones to remove conflicts."""
    before = {name: plans(name, "none").conflicts["before"]
              for name, backend in registry.UPPER_BACKENDS.items() if backend.available()}
    if not before:
        pytest.skip("no upper backend available")
    assert any(count > 0 for count in before.values()), before
    held = {(u, low): plans(u, low).objective["f4_hold_s"]
            for u, ub in registry.UPPER_BACKENDS.items() if ub.available()
            for low, lb in registry.LOWER_BACKENDS.items() if lb.available()}
    assert any(hold > 0 for hold in held.values()), held


def test_grid_mode_holds_are_whole_steps(small, plans):
    """Grid mode: departures are whole dt_s steps, and so is every hold less its rounding."""
    upper = "deap" if registry.UPPER_BACKENDS["deap"].available() else next(
        (n for n, b in registry.UPPER_BACKENDS.items() if b.available()), None)
    lower = next((n for n, b in registry.LOWER_BACKENDS.items() if b.available()), None)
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
