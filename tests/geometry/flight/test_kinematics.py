"""Kinematic limits and time-optimal speed profiles: analytic cases, limits, convex check."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from mctp.geometry.flight.kinematics import (
    KinematicLimits,
    SpeedProfile,
    min_link_time,
    time_optimal_profile,
    time_optimal_profile_convex,
)
from mctp.geometry.flight.smoothing import SmoothPath, smooth_corners

PHANTOM = KinematicLimits(v_horizontal=15.0, v_up=6.0, v_down=2.0, mass_kg=1.0,
                          thrust_min_n=9.0, thrust_max_n=16.0)
UP = np.array([0.0, 0.0, 1.0])


def profile_of(path: SmoothPath, limits: KinematicLimits = PHANTOM) -> SpeedProfile:
    """The fast profile along a smoothed path."""
    return time_optimal_profile(path.s, path.tangents, path.curvature, path.normals, limits)


def trapezoid_time(length: float, v_max: float, accel: float, decel: float) -> float:
    """Rest-to-rest time over a straight with a speed cap and constant acceleration limits."""
    ramps = v_max**2 / (2 * accel) + v_max**2 / (2 * decel)
    assert ramps <= length
    return length / v_max + v_max / (2 * accel) + v_max / (2 * decel)


def trapezoid_speed(s: np.ndarray, length: float, v_max: float, accel: float,
                    decel: float) -> np.ndarray:
    """Speed of that rest-to-rest profile at arc lengths ``s``."""
    return np.minimum.reduce([np.sqrt(2 * accel * s), np.full_like(s, v_max),
                              np.sqrt(2 * decel * np.maximum(length - s, 0.0))])


def city_route(rng: np.random.Generator) -> np.ndarray:
    """A take-off, a few legs turning at most 115 degrees and climbing gently, a landing."""
    points = [np.zeros(3), np.array([0.0, 0.0, rng.uniform(20, 80)])]
    heading = rng.uniform(0, 2 * np.pi)
    for _ in range(rng.integers(1, 5)):
        heading += rng.uniform(-2.0, 2.0)
        reach = rng.uniform(40, 200)
        points.append(points[-1] + [reach * np.cos(heading), reach * np.sin(heading),
                                    rng.uniform(-15, 15)])
    points.append(points[-1] * [1, 1, 0])
    return np.array(points)


def interval_accelerations(path: SmoothPath, profile: SpeedProfile):
    """Acceleration vectors of each moving interval evaluated at its start and its end."""
    squared = profile.v**2
    tangential = profile.tangential_acceleration
    curvature = np.where(np.isinf(path.curvature), 0.0, path.curvature)
    moving = np.flatnonzero(np.diff(path.s) > 0)
    ends = []
    for sample in (moving, moving + 1):
        ends.append(tangential[moving, None] * path.tangents[sample]
                    + (squared[sample] * curvature[sample])[:, None] * path.normals[sample])
    return ends


def test_limits_validate_and_derive():
    """Bad limits are rejected; the derived accelerations are the Phantom 2's."""
    assert PHANTOM.max_horizontal_acceleration == pytest.approx(math.sqrt(16**2 - 9.81**2))
    assert PHANTOM.max_up_acceleration == pytest.approx(16 - 9.81)
    assert PHANTOM.max_down_acceleration == pytest.approx(0.81)
    for bad in ({"thrust_max_n": 9.0}, {"thrust_min_n": 10.0}, {"v_up": 0.0},
                {"mass_kg": -1.0}, {"v_down": math.nan}):
        fields = {"v_horizontal": 15.0, "v_up": 6.0, "v_down": 2.0, "mass_kg": 1.0,
                  "thrust_min_n": 9.0, "thrust_max_n": 16.0} | bad
        with pytest.raises(ValueError, match=next(iter(bad))):
            KinematicLimits(**fields)


def test_limits_from_any_uav_object():
    """from_uav reads the six attributes and names the missing ones."""
    uav = SimpleNamespace(v_horizontal=15, v_up=6, v_down=2, mass_kg=1, thrust_min_n=9,
                          thrust_max_n=16, endurance_s=1800)
    assert KinematicLimits.from_uav(uav) == PHANTOM
    with pytest.raises(ValueError, match="thrust_max_n"):
        KinematicLimits.from_uav(SimpleNamespace(v_horizontal=15, v_up=6, v_down=2,
                                                 mass_kg=1, thrust_min_n=9))


def test_min_link_time_is_the_speed_limit_bound():
    """The link time is the slowest of the horizontal, climb and descent bounds."""
    times = min_link_time(np.array([150.0, 0.0, 30.0, 0.0]), np.array([0.0, 60.0, -20.0, 0.0]),
                          PHANTOM)
    np.testing.assert_allclose(times, [10.0, 10.0, 10.0, 0.0])
    assert min_link_time(30.0, 12.0, PHANTOM) == pytest.approx(2.0)
    assert isinstance(min_link_time(30.0, 12.0, PHANTOM), float)


def test_level_kilometre_matches_trapezoid():
    """A straight level 1 km leg: time within 0.1 % and speeds on the analytic curve."""
    path = smooth_corners(np.array([[0.0, 0.0, 50.0], [1000.0, 0.0, 50.0]]), None)
    profile = profile_of(path)
    accel = PHANTOM.max_horizontal_acceleration
    expected = trapezoid_time(1000.0, 15.0, accel, accel)
    assert profile.duration_s == pytest.approx(expected, rel=1e-3)
    np.testing.assert_allclose(profile.v, trapezoid_speed(path.s, 1000.0, 15.0, accel, accel),
                               atol=1e-6)


def test_vertical_climb_matches_analytic():
    """A 100 m climb speeds up at Tmax/m - g, holds 6 m/s and brakes at g - Tmin/m."""
    path = smooth_corners(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 100.0]]), None)
    profile = profile_of(path)
    up, down = PHANTOM.max_up_acceleration, PHANTOM.max_down_acceleration
    assert profile.duration_s == pytest.approx(trapezoid_time(100.0, 6.0, up, down), rel=1e-3)
    np.testing.assert_allclose(profile.v, trapezoid_speed(path.s, 100.0, 6.0, up, down),
                               atol=1e-6)


def test_vertical_descent_matches_analytic():
    """A 100 m descent speeds up at g - Tmin/m, holds 2 m/s and brakes at Tmax/m - g."""
    path = smooth_corners(np.array([[0.0, 0.0, 100.0], [0.0, 0.0, 0.0]]), None)
    profile = profile_of(path)
    up, down = PHANTOM.max_up_acceleration, PHANTOM.max_down_acceleration
    assert profile.duration_s == pytest.approx(trapezoid_time(100.0, 2.0, down, up), rel=1e-3)
    np.testing.assert_allclose(profile.v, trapezoid_speed(path.s, 100.0, 2.0, down, up),
                               atol=1e-6)


def test_times_follow_the_constant_acceleration_rule():
    """Each interval takes 2 ds / (v_i + v_{i+1}), also from and to rest."""
    path = smooth_corners(np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 30.0], [80.0, 0.0, 30.0]]),
                          None)
    profile = profile_of(path)
    ds = np.diff(path.s)
    steps = np.divide(2 * ds, profile.v[:-1] + profile.v[1:], out=np.zeros_like(ds),
                      where=ds > 0)
    np.testing.assert_allclose(np.diff(profile.t), steps, rtol=1e-12)
    assert profile.t[0] == 0.0 and profile.v[0] == 0.0 and profile.v[-1] == 0.0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fast_pass_matches_convex_program(seed):
    """On small random 3D paths with arcs the passes and cvxpy give the same profile."""
    # Both solve the same discretised problem, so only the solver's accuracy separates
    # them: 1e-3 relative on the time (they agree to about 1e-5).
    rng = np.random.default_rng(seed)
    route = np.cumsum(rng.uniform(-30, 30, (4, 3)) * [1, 1, 0.5], axis=0)
    path = smooth_corners(route, None, max_tangent_m=12.0, arc_step_m=2.0,
                          straight_max_step_m=5.0)
    assert np.count_nonzero(np.isfinite(path.curvature) & (path.curvature > 0)) > 4
    fast = profile_of(path)
    convex = time_optimal_profile_convex(path.s, path.tangents, path.curvature, path.normals,
                                         PHANTOM)
    assert fast.duration_s == pytest.approx(convex.duration_s, rel=1e-3)
    np.testing.assert_allclose(fast.v, convex.v, atol=0.05)


def test_profiles_respect_speed_and_thrust_limits():
    """Random city routes keep the speed limits per direction and thrust at interval ends."""
    # The thrust ball and the vertical bound hold exactly at one end of each interval; at
    # the other the error is about kappa times the change of v^2 over the interval, here
    # below 0.02 m/s^2 on the ball and 0.2 m/s^2 on the vertical bound, and |T| >= Tmin
    # holds within 0.01 N.
    rng = np.random.default_rng(11)
    for _ in range(25):
        path = smooth_corners(city_route(rng), None)
        profile = profile_of(path)
        speed = profile.v
        horizontal = speed * np.hypot(path.tangents[:, 0], path.tangents[:, 1])
        vertical = speed * path.tangents[:, 2]
        assert np.all(horizontal <= PHANTOM.v_horizontal * (1 + 1e-9))
        assert np.all(vertical <= PHANTOM.v_up * (1 + 1e-9))
        assert np.all(-vertical <= PHANTOM.v_down * (1 + 1e-9))
        repeated = np.flatnonzero(np.diff(path.s) == 0)
        np.testing.assert_array_equal(speed[repeated], speed[repeated + 1])
        for accelerations in interval_accelerations(path, profile):
            thrust = np.linalg.norm(accelerations + 9.81 * UP, axis=1)
            assert thrust.max() <= PHANTOM.max_specific_thrust + 0.02
            assert thrust.min() >= PHANTOM.min_specific_thrust - 0.01
            assert accelerations[:, 2].min() >= -PHANTOM.max_down_acceleration - 0.2


def test_level_turn_holds_the_lateral_limit():
    """On a tight level arc the speed settles at sqrt(r a_h), the lateral thrust limit."""
    route = np.array([[0.0, 0.0, 30.0], [100.0, 0.0, 30.0], [100.0, 100.0, 30.0]])
    path = smooth_corners(route, None, max_tangent_m=6.0)
    profile = profile_of(path)
    on_arc = np.isfinite(path.curvature) & (path.curvature > 0)
    lateral = profile.v[on_arc] ** 2 * path.curvature[on_arc]
    assert lateral.max() <= PHANTOM.max_horizontal_acceleration * (1 + 1e-9)
    assert lateral.max() == pytest.approx(PHANTOM.max_horizontal_acceleration, rel=1e-3)
    middle = np.flatnonzero(on_arc)[on_arc.sum() // 2]
    assert profile.v[middle] == pytest.approx(math.sqrt(6.0 * 12.6397), rel=1e-3)


def test_crest_is_limited_by_minimum_thrust():
    """Over the top of a climb the downward centripetal pull is at most g - Tmin/m."""
    route = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 60.0], [200.0, 0.0, 60.0]])
    path = smooth_corners(route, None, max_tangent_m=20.0)
    profile = profile_of(path)
    on_arc = np.isfinite(path.curvature) & (path.curvature > 0)
    top = np.flatnonzero(on_arc)[-1]  # horizontal tangent, normal straight down
    assert path.normals[top, 2] == pytest.approx(-1.0)
    assert profile.v[top] ** 2 * path.curvature[top] <= 0.81 * (1 + 1e-9)
    assert profile.v[top] == pytest.approx(math.sqrt(0.81 * 20.0), rel=1e-3)


def test_stop_points_and_start_speed():
    """Infinite curvature stops the drone; v_start is kept when feasible."""
    n = 41
    s = np.linspace(0.0, 40.0, n)
    tangents = np.tile([1.0, 0.0, 0.0], (n, 1))
    curvature = np.zeros(n)
    curvature[20] = math.inf
    profile = time_optimal_profile(s, tangents, curvature, np.zeros((n, 3)), PHANTOM,
                                   v_start=10.0, v_end=3.0)
    assert profile.v[0] == pytest.approx(10.0)
    assert profile.v[20] == 0.0
    assert profile.v[-1] == pytest.approx(3.0)


def test_profile_rejects_bad_samples():
    """Bad sample arrays raise ValueError saying what is wrong."""
    s = np.array([0.0, 1.0, 2.0])
    tangents = np.tile([1.0, 0.0, 0.0], (3, 1))
    zeros = np.zeros(3)
    with pytest.raises(ValueError, match="non-decreasing"):
        time_optimal_profile(s[::-1], tangents, zeros, np.zeros((3, 3)), PHANTOM)
    with pytest.raises(ValueError, match="tangents"):
        time_optimal_profile(s, np.zeros((3, 3)), zeros, np.zeros((3, 3)), PHANTOM)
    with pytest.raises(ValueError, match="normal"):
        time_optimal_profile(s, tangents, np.full(3, 0.1), np.zeros((3, 3)), PHANTOM)
    with pytest.raises(ValueError, match="curvature"):
        time_optimal_profile(s, tangents, np.full(3, -1.0), np.zeros((3, 3)), PHANTOM)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        time_optimal_profile(s, tangents[:2], zeros, np.zeros((3, 3)), PHANTOM)
    with pytest.raises(ValueError, match="v_start"):
        time_optimal_profile(s, tangents, zeros, np.zeros((3, 3)), PHANTOM, v_start=-1.0)
    with pytest.raises(ValueError, match="zero along a stretch"):
        time_optimal_profile(s, tangents, np.array([0.0, math.inf, math.inf]),
                             np.zeros((3, 3)), PHANTOM)


def test_speed_profile_is_read_only():
    """The profile's arrays cannot be changed."""
    path = smooth_corners(np.array([[0.0, 0.0, 0.0], [50.0, 0.0, 0.0]]), None)
    profile = profile_of(path)
    with pytest.raises(ValueError):
        profile.v[0] = 1.0
