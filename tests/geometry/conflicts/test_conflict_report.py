"""The conflict report of a timed plan: exact conflicts, labels, stations, JSON."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mctp.errors import InputError
from mctp.geometry.conflicts.offsets import UavTimeline, conflict_report
from mctp.geometry.flight.trajectory import Trajectory
from mctp.scenario.definition import ConflictRules
from tests.geometry.conflicts.test_conflict_oracle import gauge, max_gauge_rate, polylines

SPHERE = ConflictRules(separation_m=20.0)
CYLINDER = ConflictRules(separation_m=20.0, shape="cylinder", vertical_separation_m=10.0)


def _drone(uav_id: str, start: list[float], task: list[float], end: list[float],
           depart_s: float, speed: float = 15.0, work_s: float = 30.0) -> UavTimeline:
    """A drone that waits on its station, flies to a task, works there and flies on."""
    start, task, end = (np.array(p, dtype=float) for p in (start, task, end))
    out_s = float(np.linalg.norm(task - start)) / speed
    back_s = float(np.linalg.norm(end - task)) / speed
    arrive = depart_s + out_s
    leave = arrive + work_s
    land = leave + back_s
    times = [0.0, depart_s, arrive, leave, land, land + 100.0]
    points = [start, start, task, task, end, end]
    first = 1 if depart_s == 0.0 else 0  # no wait on the station
    trajectory = Trajectory(times[first:], points[first:])
    intervals = [("station", "s-" + uav_id, 0.0, depart_s),
                 ("leg", f"s-{uav_id}->task-{uav_id}", depart_s, arrive),
                 ("hover", f"task-{uav_id}", arrive, leave),
                 ("leg", f"task-{uav_id}->e-{uav_id}", leave, land),
                 ("station", "e-" + uav_id, land, land + 100.0)]
    return UavTimeline(uav_id, trajectory, intervals)


def test_one_known_crossing():
    """Two drones crossing once: one conflict at the right time, place and distance."""
    # u1 flies along y = 0 at z = 50 and passes x = 0 at t = 10 + 150 / 15 = 20 s;
    # u2 flies along x = 0 at z = 60 and passes y = 0 at t = 20 s too.
    u1 = _drone("u1", [-150, 0, 50], [300, 0, 50], [300, 300, 50], 10.0)
    u2 = _drone("u2", [0, -300, 60], [0, 300, 60], [300, 320, 80], 0.0)
    report = conflict_report([u1, u2], SPHERE)
    assert report.count == 1
    conflict = report.conflicts[0]
    assert (conflict.uav_a, conflict.uav_b) == ("u1", "u2")
    assert (conflict.kind_a, conflict.label_a) == ("leg", "s-u1->task-u1")
    assert (conflict.kind_b, conflict.label_b) == ("leg", "s-u2->task-u2")
    assert conflict.rule == "separation"
    assert conflict.t_closest_s == pytest.approx(20.0, abs=1e-9)
    np.testing.assert_allclose(conflict.xyz_m, [0.0, 0.0, 55.0], atol=1e-9)
    assert conflict.distance_m == pytest.approx(10.0, abs=1e-9)
    # |rel|^2 = 2 (15 s)^2 + 100 <= 400 for |s| <= sqrt(150) / 15 around t = 20
    half = math.sqrt(150.0) / 15.0
    assert conflict.t_start_s == pytest.approx(20.0 - half, abs=1e-9)
    assert conflict.t_end_s == pytest.approx(20.0 + half, abs=1e-9)
    text = json.dumps(report.to_json())
    assert json.loads(text)["count"] == 1


def test_crossing_over_many_samples_is_one_conflict():
    """Resampled every 0.1 s, the crossing is still one conflict with the same figures."""
    u1 = _drone("u1", [-150, 0, 50], [300, 0, 50], [300, 300, 50], 10.0)
    u2 = _drone("u2", [0, -300, 60], [0, 300, 60], [300, 320, 80], 0.0)
    coarse = conflict_report([u1, u2], SPHERE).conflicts[0]
    fine = [UavTimeline(u.id, u.trajectory.resampled(0.1), u.intervals) for u in (u1, u2)]
    report = conflict_report(fine, SPHERE)
    assert report.count == 1
    got = report.conflicts[0]
    for name in ("t_start_s", "t_end_s", "t_closest_s", "distance_m"):
        assert getattr(got, name) == pytest.approx(getattr(coarse, name), abs=1e-7)


def test_time_separated_crossing_has_no_conflict():
    """The same crossing a minute later for one drone has no conflict."""
    u1 = _drone("u1", [-150, 0, 50], [300, 0, 50], [300, 300, 50], 70.0)
    u2 = _drone("u2", [0, -300, 60], [0, 300, 60], [300, 320, 80], 0.0)
    report = conflict_report([u1, u2], SPHERE)
    assert report.count == 0
    assert report.to_json() == {"count": 0, "conflicts": []}


def test_cylinder_ignores_a_crossing_10m_apart_vertically_only_when_taller():
    """A crossing 10 m apart vertically conflicts within a 10 m cylinder, not a 9 m one."""
    u1 = _drone("u1", [-150, 0, 50], [300, 0, 50], [300, 300, 50], 10.0)
    u2 = _drone("u2", [0, -300, 60], [0, 300, 60], [300, 320, 80], 0.0)
    assert conflict_report([u1, u2], CYLINDER).count == 1
    lower = ConflictRules(shape="cylinder", vertical_separation_m=9.0)
    assert conflict_report([u1, u2], lower).count == 0


def test_hovers_on_one_task_point_conflict():
    """Two drones working at one task point at overlapping times conflict as hovers."""
    u1 = _drone("u1", [0, 0, 50], [300, 0, 50], [600, 0, 50], 0.0)
    u2 = _drone("u2", [300, 600, 50], [300, 0, 50], [300, -600, 50], 0.0, work_s=40.0)
    report = conflict_report([u1, u2], SPHERE)
    kinds = {(c.kind_a, c.kind_b) for c in report.conflicts}
    assert ("hover", "hover") in kinds
    hover = next(c for c in report.conflicts if (c.kind_a, c.kind_b) == ("hover", "hover"))
    assert hover.distance_m == pytest.approx(0.0, abs=1e-9)
    assert hover.t_start_s == pytest.approx(40.0) and hover.t_end_s == pytest.approx(50.0)


def test_station_occupancy_and_ground_drones():
    """Two drones on one station at once conflict; on nearby stations they do not."""
    a = UavTimeline("a", Trajectory([0.0, 50.0], [[0, 0, 30], [0, 0, 30]]),
                    [("station", "s1", 0.0, 50.0)])
    b = UavTimeline("b", Trajectory([0.0, 50.0], [[0, 0, 30], [0, 0, 30]]),
                    [("station", "s1", 20.0, 50.0)])
    c = UavTimeline("c", Trajectory([0.0, 50.0], [[5, 0, 30], [5, 0, 30]]),
                    [("station", "s2", 0.0, 50.0)])
    ground = UavTimeline("d", Trajectory([0.0, 50.0], [[0, 2, 30], [0, 2, 30]]), [])
    report = conflict_report([a, b, c, ground], SPHERE)
    assert report.count == 1
    conflict = report.conflicts[0]
    assert (conflict.uav_a, conflict.uav_b, conflict.rule) == ("a", "b", "station")
    assert (conflict.t_start_s, conflict.t_end_s) == (20.0, 50.0)


def test_bad_intervals_are_input_errors():
    """An unknown interval kind or reversed times are input errors."""
    trajectory = Trajectory([0.0, 1.0], [[0, 0, 0], [1, 0, 0]])
    with pytest.raises(InputError, match="kind"):
        UavTimeline("a", trajectory, [("cruise", "x", 0.0, 1.0)])
    with pytest.raises(InputError, match="t0_s"):
        UavTimeline("a", trajectory, [("leg", "x", 1.0, 0.0)])


@settings(max_examples=60, deadline=None)
@given(polylines(max_segments=5, max_duration_s=6.0), polylines(max_segments=5),
       st.lists(st.floats(-20.0, 20.0), min_size=3, max_size=3),
       st.sampled_from([SPHERE, CYLINDER]), st.integers(1, 3))
def test_report_matches_sampling(a, b, shift, rules, cuts):
    """Random two-drone timelines: conflict times and closest distances match sampling."""
    b = Trajectory(b.t_s, b.xyz_m - b.xyz_m.mean(axis=0) + a.xyz_m.mean(axis=0) + shift)
    edges_a = np.linspace(a.start_s, a.end_s, cuts + 1)
    kinds = ("leg", "hover")
    u1 = UavTimeline("u1", a, [(kinds[k % 2], f"a{k}", edges_a[k], edges_a[k + 1])
                               for k in range(cuts)])
    u2 = UavTimeline("u2", b, [("leg", "b0", b.start_s, b.end_s)])
    report = conflict_report([u1, u2], rules)
    times = np.union1d(np.arange(min(a.start_s, b.start_s), max(a.end_s, b.end_s), 0.002),
                       np.union1d(a.t_s, b.t_s))
    times = times[(times >= max(a.start_s, b.start_s)) & (times <= min(a.end_s, b.end_s))]
    values = gauge(a.position_at(times) - b.position_at(times), rules)
    spans = np.array([[c.t_start_s, c.t_end_s] for c in report.conflicts]).reshape(-1, 2)
    covered = ((times[:, None] >= spans[:, 0] - 1e-9)
               & (times[:, None] <= spans[:, 1] + 1e-9)).any(axis=1)
    r = rules.separation_m
    tolerance = max_gauge_rate(a, b, rules) * 0.002 + 1e-6
    # a grazing contact sampled a rounding error inside the separation is no conflict
    # that an exact report must list (seen: a Hypothesis example touching at 20.0 m)
    assert not ((values < r - 1e-9) & ~covered).any(), "a sampled conflict is not reported"
    assert not (covered & (values > r + tolerance)).any(), "a reported time is clear"
    for c in report.conflicts:
        inside = (times >= c.t_start_s) & (times <= c.t_end_s)
        distances = np.linalg.norm(a.position_at(times[inside])
                                   - b.position_at(times[inside]), axis=1)
        at = np.linalg.norm(a.position_at(c.t_closest_s) - b.position_at(c.t_closest_s))
        assert c.distance_m == pytest.approx(at, abs=1e-6)
        if distances.size:
            assert c.distance_m <= distances.min() + 1e-6
            assert c.distance_m >= distances.min() - tolerance
        assert c.t_start_s <= c.t_closest_s <= c.t_end_s
    labels = [(c.label_a, c.label_b, c.t_start_s) for c in report.conflicts]
    assert len(labels) == len(set(labels))
