"""Leg against hover, hover against hover, and station occupancy."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mctp.errors import InputError
from mctp.geometry.conflicts.offsets import (
    forbidden_offsets,
    hovers_conflict,
    leg_hover_window,
    station_occupancy_conflict,
)
from mctp.geometry.flight.trajectory import Trajectory, hover
from mctp.scenario.definition import ConflictRules
from tests.geometry.conflicts.test_conflict_oracle import (
    TIME_STEP_S,
    gauge,
    in_intervals,
    max_gauge_rate,
    polylines,
    straight,
)

SPHERE = ConflictRules(separation_m=20.0)
CYLINDER = ConflictRules(separation_m=20.0, shape="cylinder", vertical_separation_m=10.0)
PROPERTY = settings(max_examples=80, deadline=None)


def _sampled_window_check(leg: Trajectory, point: np.ndarray, rules: ConflictRules) -> None:
    """Check leg_hover_window against the leg sampled every 0.001 s and at its samples."""
    windows = leg_hover_window(leg, point, rules)
    times = np.union1d(np.arange(leg.start_s, leg.end_s, TIME_STEP_S / 10), leg.t_s)
    values = gauge(leg.position_at(times) - point, rules)
    r = rules.separation_m
    inside = in_intervals(times - leg.start_s, windows)
    tolerance = max_gauge_rate(leg, Trajectory([0.0], [point]), rules) * TIME_STEP_S / 10
    assert not ((values < r) & ~inside).any(), "a time within the separation is missed"
    assert not (inside & (values > r + tolerance + 1e-6)).any(), "a window time is clear"
    ends = windows.ravel() + leg.start_s
    at_ends = gauge(leg.position_at(ends) - point, rules)
    interior = ~(np.isclose(ends, leg.start_s) | np.isclose(ends, leg.end_s))
    np.testing.assert_allclose(at_ends[interior], r, atol=1e-6)


@PROPERTY
@given(polylines(max_segments=5, max_duration_s=10.0),
       st.lists(st.floats(-40.0, 40.0), min_size=3, max_size=3),
       st.sampled_from([SPHERE, CYLINDER]))
def test_leg_hover_window_matches_sampling(leg, offset, rules):
    """Random legs against a point near them: windows agree with dense sampling."""
    point = leg.xyz_m.mean(axis=0) + np.array(offset)
    _sampled_window_check(leg, point, rules)


def test_leg_passing_over_a_hover():
    """A leg at 10 m/s passing 12 m above a hover point: closed-form window."""
    leg = straight([-100, 0, 62], [100, 0, 62], 5.0, 25.0)
    half = np.sqrt(20.0 ** 2 - 12.0 ** 2) / 10.0
    np.testing.assert_allclose(leg_hover_window(leg, [0, 0, 50], SPHERE),
                               [[10.0 - half, 10.0 + half]], atol=1e-9)
    assert leg_hover_window(leg, [0, 0, 50], CYLINDER).shape == (0, 2)


def test_leg_leaving_the_hover_point():
    """A leg leaving the hover point is in its window from the departure."""
    leg = straight([0, 0, 50], [150, 0, 50], 0.0, 10.0)
    np.testing.assert_allclose(leg_hover_window(leg, [0, 0, 50], SPHERE), [[0.0, 20 / 15]])


@PROPERTY
@given(polylines(max_segments=4, max_duration_s=8.0),
       st.lists(st.floats(-30.0, 30.0), min_size=3, max_size=3),
       st.floats(-20.0, 40.0), st.one_of(st.just(0.0), st.floats(0.05, 15.0)),
       st.floats(-30.0, 60.0))
def test_window_rule_is_the_hover_as_a_trajectory(leg, offset, hover_start, length, depart):
    """The lower level's window rule conflicts exactly when the hover flown as a
    trajectory has the departure in its forbidden offsets."""
    point = leg.xyz_m.mean(axis=0) + np.array(offset)
    leg = leg.shifted(-leg.start_s)
    windows = leg_hover_window(leg, point, SPHERE)
    by_windows = bool(((depart + windows[:, 1] >= hover_start)
                       & (depart + windows[:, 0] <= hover_start + length)).any())
    offsets = forbidden_offsets(hover(point, hover_start, length), leg, SPHERE)
    by_offsets = bool(in_intervals(np.array([depart]), offsets)[0])
    near_an_end = np.isclose(np.concatenate((depart + windows[:, 1] - hover_start,
                                             depart + windows[:, 0] - hover_start - length)),
                             0.0, atol=1e-6).any()
    if not near_an_end:
        assert by_windows == by_offsets


@pytest.mark.parametrize(("p", "q", "rules", "expected"), [
    ([0, 0, 50], [0, 0, 50], SPHERE, True),
    ([0, 0, 50], [12, 0, 66], SPHERE, True),
    ([0, 0, 50], [12, 0, 67], SPHERE, False),
    ([0, 0, 50], [0, 20, 50], SPHERE, True),
    ([0, 0, 50], [19, 0, 59], CYLINDER, True),
    ([0, 0, 50], [19, 0, 61], CYLINDER, False),
    ([0, 0, 50], [21, 0, 50], CYLINDER, False),
])
def test_hovers_conflict(p, q, rules, expected):
    """Hovers conflict within the separation (sphere or cylinder), contact included."""
    assert hovers_conflict(p, q, rules) is expected
    assert hovers_conflict(q, p, rules) is expected


@PROPERTY
@given(st.lists(st.floats(-30.0, 30.0), min_size=3, max_size=3),
       st.sampled_from([SPHERE, CYLINDER]))
def test_hovers_conflict_is_the_forbidden_set_of_two_hovers(offset, rules):
    """Two hovers conflict exactly when, flown as trajectories, offset 0 is forbidden."""
    p = np.array([100.0, 200.0, 50.0])
    q = p + np.array(offset)
    overlapping = forbidden_offsets(hover(p, 0.0, 10.0), hover(q, 0.0, 10.0), rules)
    expected = bool(in_intervals(np.array([0.0]), overlapping)[0])
    assert hovers_conflict(p, q, rules) is expected


def test_station_occupancy_is_the_same_station():
    """Station occupancy: same station point only, whatever the separation."""
    assert station_occupancy_conflict([5, 5, 30], [5, 5, 30])
    assert not station_occupancy_conflict([5, 5, 30], [5, 15, 30])
    assert hovers_conflict([5, 5, 30], [5, 15, 30], SPHERE)


def test_bad_point_is_an_input_error():
    """A point that is not three finite numbers is an input error."""
    with pytest.raises(InputError, match="point"):
        leg_hover_window(straight([0, 0, 0], [1, 0, 0], 0, 1), [0, 0], SPHERE)
    with pytest.raises(InputError):
        hovers_conflict([0, 0, np.nan], [0, 0, 0], SPHERE)
