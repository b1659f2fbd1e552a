"""Corner smoothing: tangent arcs inside their corners, blocked arcs, sampling, properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from mctp.geometry.flight.kinematics import KinematicLimits, time_optimal_profile
from mctp.geometry.flight.smoothing import (
    MAX_ARC_ANGLE_STEP_RAD,
    STRAIGHT_FIRST_STEP_M,
    SmoothPath,
    smooth_corners,
)

PHANTOM = KinematicLimits(15.0, 6.0, 2.0, 1.0, 9.0, 16.0)


def on_arcs(path: SmoothPath) -> np.ndarray:
    """Mask of the samples on arcs."""
    return np.isfinite(path.curvature) & (path.curvature > 0)


def corner_triangles(path: SmoothPath) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """``(A, P, B)`` of each rounded corner: arc start, route point, arc end."""
    route, lengths = path.route_xyz, path.tangent_lengths_m
    triangles = []
    for c in range(1, len(route) - 1):
        if lengths[c] > 0:
            incoming = route[c] - route[c - 1]
            outgoing = route[c + 1] - route[c]
            triangles.append((route[c] - lengths[c] * incoming / np.linalg.norm(incoming),
                              route[c],
                              route[c] + lengths[c] * outgoing / np.linalg.norm(outgoing)))
    return triangles


def in_triangle(point: np.ndarray, triangle, tolerance: float = 1e-6) -> bool:
    """Whether ``point`` lies in the (3D) triangle, within ``tolerance`` metres."""
    a, p, b = triangle
    edges = np.column_stack((p - a, b - a))
    weights, *_ = np.linalg.lstsq(edges, point - a, rcond=None)
    off_plane = np.linalg.norm(edges @ weights - (point - a))
    scale = tolerance / max(np.linalg.norm(p - a), np.linalg.norm(b - a))
    return bool(off_plane <= tolerance and weights.min() >= -scale
                and weights.sum() <= 1 + scale)


def tangent_turns(path: SmoothPath) -> np.ndarray:
    """Angle between consecutive tangents, except across sharp corners (stops)."""
    cosine = np.clip(np.sum(path.tangents[1:] * path.tangents[:-1], axis=1), -1, 1)
    turns = np.arccos(cosine)
    stop_pair = np.isinf(path.curvature[1:]) & np.isinf(path.curvature[:-1])
    return turns[~stop_pair]


def test_straight_route_is_sampled_densely_at_its_ends():
    """A two-point route has no arcs; samples lie on it, denser near both ends."""
    start, end = np.array([10.0, 20.0, 30.0]), np.array([310.0, 420.0, 30.0])
    path = smooth_corners(np.array([start, end]), None)
    assert path.length_m == pytest.approx(500.0)
    assert np.all(path.curvature == 0) and np.all(path.normals == 0)
    np.testing.assert_allclose(path.xyz, start + path.s[:, None] * (end - start) / 500.0)
    np.testing.assert_allclose(path.tangents, np.tile([0.6, 0.8, 0.0], (len(path.s), 1)))
    steps = np.diff(path.s)
    assert steps[0] == pytest.approx(STRAIGHT_FIRST_STEP_M)
    assert steps[-1] == pytest.approx(STRAIGHT_FIRST_STEP_M)
    assert steps.max() <= 20.0 + 1e-9
    assert len(path.s) < 100


def test_corner_arc_is_tangent_round_and_inside_its_corner():
    """A 90 degree corner: arc of radius L tangent to both legs, in the corner's triangle."""
    route = np.array([[0.0, 0.0, 10.0], [100.0, 0.0, 10.0], [100.0, 80.0, 10.0]])
    path = smooth_corners(route, None, max_tangent_m=20.0)
    arc = on_arcs(path)
    assert path.tangent_lengths_m.tolist() == [0.0, 20.0, 0.0]
    np.testing.assert_allclose(path.curvature[arc], 1 / 20.0)
    centre = np.array([80.0, 20.0, 10.0])
    np.testing.assert_allclose(np.linalg.norm(path.xyz[arc] - centre, axis=1), 20.0)
    np.testing.assert_allclose(path.normals[arc],
                               (centre - path.xyz[arc]) / 20.0, atol=1e-12)
    first, last = np.flatnonzero(arc)[[0, -1]]
    np.testing.assert_allclose(path.xyz[first], [80.0, 0.0, 10.0], atol=1e-12)
    np.testing.assert_allclose(path.xyz[last], [100.0, 20.0, 10.0], atol=1e-12)
    np.testing.assert_allclose(path.tangents[first], [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(path.tangents[last], [0.0, 1.0, 0.0], atol=1e-12)
    (triangle,) = corner_triangles(path)
    assert all(in_triangle(point, triangle) for point in path.xyz[arc])
    assert tangent_turns(path).max() <= MAX_ARC_ANGLE_STEP_RAD + 1e-6
    assert path.length_m == pytest.approx(80.0 + 60.0 + 10.0 * math.pi)
    assert path.length_m < 180.0


def test_arc_joins_repeat_the_sample_with_both_curvatures():
    """Where a straight meets an arc, two samples share place and s: curvature 0, then 1/r."""
    route = np.array([[0.0, 0.0, 10.0], [100.0, 0.0, 10.0], [100.0, 80.0, 10.0]])
    path = smooth_corners(route, None, max_tangent_m=20.0)
    joins = np.flatnonzero(np.diff(path.s) == 0)
    assert len(joins) == 2
    for i in joins:
        np.testing.assert_array_equal(path.xyz[i], path.xyz[i + 1])
        np.testing.assert_allclose(path.tangents[i], path.tangents[i + 1], atol=1e-12)
        assert sorted([path.curvature[i], path.curvature[i + 1]]) == pytest.approx([0, 0.05])


def test_corner_in_3d_stays_in_the_plane_of_its_legs():
    """A climbing corner's arc lies in the plane of the two segments, tangent to both."""
    route = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 50.0], [60.0, 80.0, 70.0]])
    path = smooth_corners(route, None, max_tangent_m=15.0)
    arc = on_arcs(path)
    plane_normal = np.cross(route[1] - route[0], route[2] - route[1])
    plane_normal /= np.linalg.norm(plane_normal)
    np.testing.assert_allclose((path.xyz[arc] - route[1]) @ plane_normal, 0.0, atol=1e-9)
    np.testing.assert_allclose(path.tangents[arc] @ plane_normal, 0.0, atol=1e-12)
    assert tangent_turns(path).max() <= MAX_ARC_ANGLE_STEP_RAD + 1e-6
    (triangle,) = corner_triangles(path)
    assert all(in_triangle(point, triangle) for point in path.xyz[arc])


def test_blocked_arcs_leave_sharp_corners_where_the_drone_stops():
    """When is_clear always refuses, every corner is sharp: a stop on the route itself."""
    route = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 40.0], [90.0, 0.0, 40.0],
                      [90.0, 70.0, 55.0], [90.0, 70.0, 0.0]])
    path = smooth_corners(route, lambda points: False)
    assert np.all(path.tangent_lengths_m == 0) and path.sharp_corner_count == 3
    stops = np.flatnonzero(np.isinf(path.curvature))
    assert len(stops) == 6
    for corner, (first, second) in enumerate(stops.reshape(-1, 2), start=1):
        np.testing.assert_array_equal(path.xyz[first], route[corner])
        np.testing.assert_array_equal(path.xyz[second], route[corner])
        assert path.s[first] == path.s[second]
    assert path.length_m == pytest.approx(np.linalg.norm(np.diff(route, axis=0), axis=1).sum())
    profile = time_optimal_profile(path.s, path.tangents, path.curvature, path.normals,
                                   PHANTOM)
    np.testing.assert_array_equal(profile.v[stops], 0.0)


def test_blocked_arc_is_halved_until_clear():
    """An arc that must stay within 6 m of its corner gets L = 20 / 4 = 5 m."""
    route = np.array([[0.0, 0.0, 10.0], [100.0, 0.0, 10.0], [100.0, 80.0, 10.0]])
    calls = []

    def near_corner(points: np.ndarray) -> bool:
        calls.append(points)
        return bool(np.linalg.norm(points - route[1], axis=1).max() <= 6.0)

    path = smooth_corners(route, near_corner, max_tangent_m=20.0)
    assert path.tangent_lengths_m[1] == pytest.approx(5.0)
    assert len(calls) == 3
    for points, tangent_length in zip(calls, (20.0, 10.0, 5.0), strict=True):
        np.testing.assert_allclose(points[0], [100.0 - tangent_length, 0.0, 10.0], atol=1e-12)
        np.testing.assert_allclose(points[-1], [100.0, tangent_length, 10.0], atol=1e-12)
    sharp = smooth_corners(route, near_corner, max_tangent_m=20.0, max_halvings=1)
    assert sharp.tangent_lengths_m[1] == 0.0


def test_tangent_length_is_at_most_half_of_each_leg():
    """Arcs of consecutive corners meet at most at the middle of the leg between them."""
    route = np.array([[0.0, 0.0, 10.0], [100.0, 0.0, 10.0], [100.0, 12.0, 10.0],
                      [0.0, 12.0, 10.0]])
    path = smooth_corners(route, None, max_tangent_m=20.0)
    np.testing.assert_allclose(path.tangent_lengths_m, [0.0, 6.0, 6.0, 0.0])
    assert np.all(np.diff(path.s) >= 0)
    middle = np.flatnonzero(np.all(np.isclose(path.xyz, [100.0, 6.0, 10.0]), axis=1))
    assert len(middle) == 2  # the two arcs' end and start, with no straight between
    assert tangent_turns(path).max() <= MAX_ARC_ANGLE_STEP_RAD + 1e-6


def test_route_is_cleaned_and_u_turns_stay_sharp():
    """Repeated and collinear points go; a reversal is a stop, not an arc."""
    route = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [50.0, 0.0, 0.0], [80.0, 0.0, 0.0],
                      [80.0, 0.0, 0.0], [20.0, 0.0, 0.0]])
    path = smooth_corners(route, None)
    np.testing.assert_array_equal(path.route_xyz, [[0.0, 0.0, 0.0], [80.0, 0.0, 0.0],
                                                   [20.0, 0.0, 0.0]])
    assert path.sharp_corner_count == 1
    assert path.length_m == pytest.approx(140.0)


def test_single_point_route():
    """A route of one (repeated) point is a single sample of zero length."""
    path = smooth_corners(np.array([[1.0, 2.0, 3.0], [1.0, 2.0, 3.0]]), None)
    assert path.length_m == 0.0
    np.testing.assert_array_equal(path.xyz, [[1.0, 2.0, 3.0]])


def test_bad_input_is_rejected():
    """Bad routes and parameters raise ValueError naming what is wrong."""
    with pytest.raises(ValueError, match="shape"):
        smooth_corners(np.zeros((3, 2)), None)
    with pytest.raises(ValueError, match="finite"):
        smooth_corners(np.array([[0.0, 0.0, 0.0], [np.nan, 0.0, 0.0]]), None)
    with pytest.raises(ValueError, match="arc_step_m"):
        smooth_corners(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), None, arc_step_m=0.0)


def test_smooth_path_is_read_only():
    """The path's arrays cannot be changed."""
    path = smooth_corners(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), None)
    with pytest.raises(ValueError):
        path.xyz[0, 0] = 1.0


coordinate = st.floats(-300.0, 300.0, allow_nan=False)
height = st.floats(0.0, 120.0, allow_nan=False)
routes = st.lists(st.tuples(coordinate, coordinate, height), min_size=2, max_size=6).map(
    np.array).filter(lambda r: np.linalg.norm(np.diff(r, axis=0), axis=1).min() > 1.0)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.filter_too_much])
@given(route=routes, max_tangent=st.floats(0.5, 40.0), block=st.booleans())
def test_smoothing_properties_on_random_routes(route, max_tangent, block):
    """Random routes: monotone s, tangent arcs inside corners, no longer than the route."""
    blocked = {"count": 0}

    def sometimes_clear(points: np.ndarray) -> bool:
        blocked["count"] += 1
        return not (block and blocked["count"] % 2)

    path = smooth_corners(route, sometimes_clear, max_tangent_m=max_tangent)
    steps = np.diff(path.s)
    assert path.s[0] == 0.0 and np.all(steps >= 0) and path.length_m == path.s[-1]
    route_length = np.linalg.norm(np.diff(path.route_xyz, axis=0), axis=1).sum()
    assert path.length_m <= route_length * (1 + 1e-12) + 1e-9
    np.testing.assert_array_equal(path.xyz[[0, -1]], route[[0, -1]])
    np.testing.assert_allclose(np.linalg.norm(path.tangents, axis=1), 1.0)
    chords = np.linalg.norm(np.diff(path.xyz, axis=0), axis=1)
    assert np.all(chords <= steps + 1e-9)
    assert np.all(path.curvature >= 0)
    assert tangent_turns(path).max(initial=0.0) <= MAX_ARC_ANGLE_STEP_RAD + 1e-6
    triangles = corner_triangles(path)
    for point in path.xyz[on_arcs(path)]:
        assert any(in_triangle(point, triangle) for triangle in triangles)
    profile = time_optimal_profile(path.s, path.tangents, path.curvature, path.normals,
                                   PHANTOM)
    assert np.all(np.isfinite(profile.t)) and np.all(profile.v >= 0)
    np.testing.assert_array_equal(profile.v[np.isinf(path.curvature)], 0.0)
