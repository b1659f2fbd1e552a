"""Temporal buffer: plans deconflicted with buffer B survive per-drone shifts within B/2."""

from __future__ import annotations

import dataclasses
import random

import numpy as np
import pytest

from mctp.geometry.conflicts.offsets import (
    conflict_report,
    widen_intervals,
    widen_steps,
)
from mctp.models.lower import build_holding_problem, check_holds
from mctp.plans.schedule import build_schedule, timelines
from mctp.plans.validate import validate
from mctp.solvers.registry import get_lower
from tests.solvers.lower.setting import separated_setting
from tests.solvers.lower.test_backends import random_plan

BUFFER_S = 6.0
#: The validator's rules about timing (random plans serve only some tasks).
TIMING_RULES = ("separation", "stations", "buffer")


@pytest.fixture(scope="module")
def setting(virtual_scenario, virtual_flight_data):
    """Paper-virtual at 40 m separation, its problem, leg cache and flight data."""
    return separated_setting(virtual_scenario, virtual_flight_data)


def _airborne(uav) -> list[tuple[float, float]]:
    """Take-off to station landing, per sortie (what can lose separation)."""
    out, start = [], None
    for v in uav.visits:
        if v.kind == "station":
            if start is not None:
                out.append((start, v.arrive_s))
            start = v.depart_s
    return out


def _losses(schedule, rules, shifts: np.ndarray, dt: float = 0.05) -> int:
    """Brute force: samples of per-drone shifts ``(S, U)`` that lose separation (sphere)
    or put two drones on one station at once, by sampling every ``dt`` seconds."""
    uavs = schedule.uavs
    horizon = max(u.end_s for u in uavs) + np.abs(shifts).max() + 1.0
    times = np.arange(0.0, horizon, dt)
    lost = 0
    for shift in shifts:
        pos, on = [], []
        for u, s in zip(uavs, shift, strict=True):
            mask = np.zeros(len(times), dtype=bool)
            for a, b in _airborne(u):
                mask |= (times > a + s) & (times < b + s)
            on.append(mask)
            pos.append(u.trajectory.position_at(times - s))
        bad = False
        for i in range(len(uavs)):
            for j in range(i + 1, len(uavs)):
                both = on[i] & on[j]
                d = np.linalg.norm(pos[i][both] - pos[j][both], axis=1)
                bad |= bool((d < rules.separation_m - 1e-6).any())
        stays: dict[str, list] = {}
        for u, s in zip(uavs, shift, strict=True):
            for k, v in enumerate(u.visits):
                if v.kind == "station":
                    leave = np.inf if v.depart_s is None else v.depart_s + s
                    arrive = -np.inf if k == 0 else v.arrive_s + s
                    stays.setdefault(v.node, []).append((arrive, leave))
        for uses in stays.values():
            uses.sort()
            bad |= any(b0 < a1 - 1e-6 for (_, a1), (b0, _) in zip(uses[:-1], uses[1:],
                                                                   strict=True))
        lost += bad
    return lost


def _deconflict(setting, plan, rules):
    scenario, problem, xyz, cache, data = setting
    holding = build_holding_problem(problem, plan, cache, xyz, rules)
    result = get_lower("cpsat").load()(holding, time_limit_s=30)
    assert result.status == "optimal", result.message
    assert check_holds(holding, np.array(result.holds_s))[0]
    return holding, build_schedule(problem, plan, data.leg, xyz,
                                   holds_s=holding.plan_holds(result.holds_s))


def test_buffered_plans_survive_shifts_within_half_the_buffer(setting):
    """Done-when 1: random plans deconflicted with buffer B keep the separation under
    every sampled per-drone shift within [-B/2, B/2] (corners included); the same plans
    deconflicted without a buffer do not, so the test can fail."""
    scenario, problem = setting[0], setting[1]
    buffered = dataclasses.replace(scenario.conflicts, time_buffer_s=BUFFER_S)
    rng = random.Random(5)
    np_rng = np.random.default_rng(5)
    tried = fragile = 0
    for _ in range(30):
        plan = random_plan(rng, problem, 4, 3)
        holding0, plain = _deconflict(setting, plan, scenario.conflicts)
        if check_holds(holding0, np.zeros(holding0.n_holds))[0] and tried:
            continue  # conflict-free at zero hold: keep the plans that need the lower level
        holding, schedule = _deconflict(setting, plan, buffered)
        half = BUFFER_S / 2
        corners = np.array(np.meshgrid(*[[-half, half]] * len(plan.routes))).reshape(
            len(plan.routes), -1).T
        shifts = np.vstack([corners, np_rng.uniform(-half, half, (24, len(plan.routes)))])
        assert _losses(schedule, scenario.conflicts, shifts) == 0
        fragile += _losses(plain, scenario.conflicts, shifts) > 0
        # the validator and the conflict report honour the buffer
        report = validate(dataclasses.replace(scenario, conflicts=buffered), schedule)
        assert not [v for v in report.violations if v.rule in TIMING_RULES]
        assert conflict_report(timelines(schedule), buffered).count == 0
        tried += 1
        if tried == 4:
            break
    assert tried == 4
    assert fragile >= 1, "without a buffer some plan should lose separation under shifts"


def test_validator_and_report_flag_unbuffered_plans(setting):
    """A plan deconflicted without a buffer, checked under one: both the validator and
    the conflict report name buffer conflicts, and agree on whether there are any."""
    scenario, problem = setting[0], setting[1]
    buffered = dataclasses.replace(scenario.conflicts, time_buffer_s=BUFFER_S)
    rng = random.Random(5)
    seen = 0
    for _ in range(30):
        plan = random_plan(rng, problem, 4, 3)
        holding, plain = _deconflict(setting, plan, scenario.conflicts)
        if check_holds(holding, np.zeros(holding.n_holds))[0]:
            continue
        report = conflict_report(timelines(plain), buffered)
        assert conflict_report(timelines(plain), scenario.conflicts).count == 0
        checked = validate(dataclasses.replace(scenario, conflicts=buffered), plain)
        buffer_rows = [v for v in checked.violations if v.rule == "buffer"]
        assert bool(buffer_rows) == (report.count > 0), (buffer_rows, report.to_json())
        assert all(c.rule == "buffer" and abs(c.shift_s) <= BUFFER_S
                   for c in report.conflicts)
        seen += report.count > 0
        if seen == 2:
            break
    assert seen == 2


def test_widening_helpers():
    """Intervals grow by B on both sides and merge; grid steps by ceil(B / dt)."""
    out = widen_intervals(np.array([[0.0, 1.0], [4.0, 5.0]]), 1.5)
    assert out.tolist() == [[-1.5, 6.5]]
    assert widen_intervals(np.array([[0.0, 1.0]]), 0.0).tolist() == [[0.0, 1.0]]
    assert widen_steps(np.array([3, 9]), 10.0, 10.0).tolist() == [2, 3, 4, 8, 9, 10]
    assert widen_steps(np.array([3]), 11.0, 10.0).tolist() == [1, 2, 3, 4, 5]
