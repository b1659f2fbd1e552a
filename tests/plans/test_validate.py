"""The independent validator: a valid plan passes, each corruption is named exactly."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mctp.geometry.flight.trajectory import Trajectory
from mctp.pipeline.bilevel import solve
from mctp.plans.validate import validate


@pytest.fixture(scope="module")
def single(virtual_scenario, virtual_flight_data):
    """A one-drone plan of paper-virtual (q1 high), so that no separation rule applies."""
    scenario = dataclasses.replace(virtual_scenario, objective=dataclasses.replace(
        virtual_scenario.objective, q1=50.0))
    return scenario, solve(scenario, "deap", seed=2, params={"generations": 60},
                           flight_data=virtual_flight_data)


@pytest.fixture(scope="module")
def fleet(virtual_scenario, virtual_flight_data):
    """A several-drone plan of paper-virtual (the paper's GA without its memetic step, so
    that some drones' paths cross, which the time-shift test needs)."""
    scenario = dataclasses.replace(virtual_scenario, objective=dataclasses.replace(
        virtual_scenario.objective, q1=0.5))
    return scenario, solve(scenario, "deap", seed=2,
                           params={"generations": 60, "memetic": 0, "offspring_ls": 0.0},
                           flight_data=virtual_flight_data)


def rules(report):
    """The set of (rule, message) pairs of a report."""
    return {v.rule for v in report.violations}


def test_valid_plan_passes(single):
    """The solver's one-drone plan passes every check."""
    scenario, plan = single
    assert len(plan.uavs) == 1
    report = validate(scenario, plan)
    assert report.valid, [v.message for v in report.violations]


def _replace_uav(plan, k, **changes):
    uavs = list(plan.uavs)
    uavs[k] = dataclasses.replace(uavs[k], **changes)
    return dataclasses.replace(plan, uavs=tuple(uavs))


def test_sample_inside_building(single):
    """A trajectory sample moved inside a building is named with the building."""
    scenario, plan = single
    traj = plan.uavs[0].trajectory
    xyz = np.array(traj.xyz_m)
    mid = len(xyz) // 2
    c = scenario.city.footprints[10].centroid
    xyz[mid] = [c.x, c.y, 10.0]
    bad = _replace_uav(plan, 0, trajectory=Trajectory(traj.t_s, xyz))
    report = validate(scenario, bad)
    assert any(v.rule == "buildings" and f"building '{scenario.city.ids[10]}'" in v.message
               for v in report.violations)


def test_thrust_beyond_the_drone(single):
    """A 10 cm sideways kink at speed (within the speed limits) needs more thrust than the
    drone has: named as a thrust violation at that time; the plan itself has none."""
    scenario, plan = single
    traj = plan.uavs[0].trajectory
    t, xyz = np.array(traj.t_s), np.array(traj.xyz_m)
    step = np.diff(xyz, axis=0) / np.diff(t)[:, None]
    speed = np.hypot(step[:, 0], step[:, 1])
    k = int(np.argmax(speed[1:-1] * (np.diff(t)[1:-1] > 0.05))) + 1  # a fast sample
    side = np.array([-step[k, 1], step[k, 0], 0.0]) / speed[k]
    xyz[k] += 0.1 * side
    bad = _replace_uav(plan, 0, trajectory=Trajectory(t, xyz))
    report = validate(scenario, bad)
    thrust = [v for v in report.violations if v.rule == "thrust"]
    assert thrust and abs(thrust[0].time_s - t[k]) < 0.5, rules(report)
    assert "thrust" not in rules(validate(scenario, plan))


def test_task_dropped(single):
    """A task dropped from the visits is reported as served 0 times."""
    scenario, plan = single
    visits = plan.uavs[0].visits
    k = next(i for i, v in enumerate(visits) if v.kind == "task")
    dropped = visits[k].node
    bad = _replace_uav(plan, 0, visits=visits[:k] + visits[k + 1:])
    report = validate(scenario, bad)
    assert any(v.rule == "tasks" and f"task '{dropped}' is served 0 times" in v.message
               for v in report.violations)


def test_negative_hold(single):
    """A hold made negative is named with the drone and node."""
    scenario, plan = single
    visits = list(plan.uavs[0].visits)
    v = visits[2]
    visits[2] = dataclasses.replace(v, hold_s=-5.0, depart_s=v.depart_s - 5.0)
    report = validate(scenario, _replace_uav(plan, 0, visits=tuple(visits)))
    assert any(x.rule == "times" and "hold_s is negative" in x.message and x.node == v.node
               for x in report.violations)


def test_objective_misreported(single):
    """A misreported objective is caught."""
    scenario, plan = single
    objective = dict(plan.objective, f2_distance_m=plan.objective["f2_distance_m"] + 100.0)
    report = validate(scenario, dataclasses.replace(plan, objective=objective))
    assert [v.rule for v in report.violations] == ["objective"]
    assert "f2_distance_m" in report.violations[0].message


def test_time_shift_into_conflict(fleet):
    """Delaying one drone so it meets another gives a separation violation naming both."""
    scenario, plan = fleet
    base = validate(scenario, plan)
    before = {v.uavs for v in base.violations if v.rule == "separation"}
    # find two drones and a delay of the second that brings it within 5 m of the first
    found = None
    for ia, a in enumerate(plan.uavs):
        t = np.arange(0.0, a.end_s, 0.5)
        pa = a.trajectory.position_at(t)
        for ib, b in enumerate(plan.uavs):
            if ib == ia or found:
                continue
            for delay in np.arange(0.5, a.end_s, 0.5):
                pb = b.trajectory.position_at(t - delay)
                airborne = (t - delay > b.visits[0].depart_s + 1) & (t - delay < b.end_s - 1) & (
                    t > a.visits[0].depart_s + 1) & (t < a.end_s - 1)
                if (airborne & (np.linalg.norm(pa - pb, axis=1) < 5.0)).any():
                    found = (ia, ib, delay)
                    break
        if found:
            break
    assert found, "no delay brings two of these drones together"
    ia, ib, delay = found
    a, b = plan.uavs[ia], plan.uavs[ib]
    visits = tuple(dataclasses.replace(
        v, arrive_s=v.arrive_s + (delay if k else 0.0),
        hold_s=v.hold_s + (delay if k == 0 else 0.0),
        depart_s=None if v.depart_s is None else v.depart_s + delay)
        for k, v in enumerate(b.visits))
    shifted = _replace_uav(plan, ib, visits=visits, trajectory=b.trajectory.shifted(delay))
    report = validate(scenario, shifted)
    after = {v.uavs for v in report.violations if v.rule == "separation"}
    assert tuple(sorted((a.id, b.id), key=[u.id for u in plan.uavs].index)) in after - before


def test_validator_cli(capsys, single, tmp_path, virtual_scenario_file):
    """`mctp validate` exits 0 on a valid plan and 1 with the list on a broken one."""
    from mctp.cli import main

    scenario, plan = single
    good = plan.save(tmp_path / "good.json")
    assert main(["validate", str(virtual_scenario_file), str(good)]) == 0
    objective = dict(plan.objective, f4_hold_s=12.0)
    bad = dataclasses.replace(plan, objective=objective).save(tmp_path / "bad.json")
    assert main(["validate", str(virtual_scenario_file), str(bad)]) == 1
    assert "objective.f4_hold_s is 12" in capsys.readouterr().out


@settings(max_examples=40, deadline=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_fuzzed_plans_never_crash_the_validator(data, single):
    """Random corruptions of a plan's times and positions are reported, never raised."""
    scenario, plan = single
    uav = plan.uavs[0]
    visits = list(uav.visits)
    k = data.draw(st.integers(0, len(visits) - 1))
    field = data.draw(st.sampled_from(["arrive_s", "work_s", "hold_s", "node", "kind"]))
    value = data.draw(st.one_of(st.floats(-1e4, 1e4), st.sampled_from(["i1", "s1", "zz"])))
    if field in ("node", "kind"):
        value = str(value) if field == "node" else data.draw(st.sampled_from(["task", "station"]))
    elif isinstance(value, str):
        value = 0.0
    visits[k] = dataclasses.replace(visits[k], **{field: value})
    xyz = np.array(uav.trajectory.xyz_m)
    j = data.draw(st.integers(0, len(xyz) - 1))
    xyz[j] += data.draw(st.floats(-500, 500))
    bad = _replace_uav(plan, 0, visits=tuple(visits),
                       trajectory=Trajectory(uav.trajectory.t_s, xyz))
    report = validate(scenario, bad)
    assert isinstance(report.valid, bool)
