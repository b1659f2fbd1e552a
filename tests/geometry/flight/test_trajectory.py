"""Trajectories: interpolation, JSON round trip and validation, time-optimal flights."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from mctp.errors import InputError
from mctp.geometry.flight.kinematics import KinematicLimits, time_optimal_profile
from mctp.geometry.flight.smoothing import smooth_corners
from mctp.geometry.flight.trajectory import (
    Trajectory,
    concatenate_trajectories,
    hover,
    time_optimal_trajectory,
)

PHANTOM = KinematicLimits(15.0, 6.0, 2.0, 1.0, 9.0, 16.0)
ROUTE = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 40.0], [180.0, 30.0, 40.0],
                  [330.0, 190.0, 55.0], [330.0, 190.0, 0.0]])


def sample_trajectory() -> Trajectory:
    """Three samples: a climb, then a leg."""
    return Trajectory(np.array([0.0, 2.0, 4.0]),
                      np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 10.0], [30.0, 40.0, 10.0]]))


def distance_to_polyline(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Distance from each point to the nearest segment of the polyline."""
    start, end = polyline[:-1], polyline[1:]
    edge = end - start
    length_sq = np.maximum(np.sum(edge**2, axis=1), 1e-300)
    along = np.clip(np.einsum("psk,sk->ps", points[:, None] - start[None], edge) / length_sq,
                    0.0, 1.0)
    nearest = start[None] + along[..., None] * edge[None]
    return np.linalg.norm(points[:, None] - nearest, axis=2).min(axis=1)


def test_position_at_samples_between_and_outside():
    """Positions: exact at samples, linear between, held before the start and after the end."""
    trajectory = sample_trajectory()
    np.testing.assert_array_equal(trajectory.position_at(trajectory.t_s), trajectory.xyz_m)
    np.testing.assert_allclose(trajectory.position_at(3.0), [15.0, 20.0, 10.0])
    np.testing.assert_allclose(trajectory.position_at(np.array([[0.5], [-1.0], [9.0]])),
                               [[[0.0, 0.0, 2.5]], [[0.0, 0.0, 0.0]], [[30.0, 40.0, 10.0]]])
    assert trajectory.duration_s == 4.0 and trajectory.length_m == pytest.approx(60.0)
    assert trajectory.start_s == 0.0 and trajectory.end_s == 4.0


def test_velocity_is_that_of_the_interval():
    """Velocity is piecewise constant, from the interval after a sample, zero outside."""
    trajectory = sample_trajectory()
    np.testing.assert_allclose(trajectory.velocity_at(np.array([0.0, 1.0, 2.0, 3.9, 4.0, -1])),
                               [[0, 0, 5], [0, 0, 5], [15, 20, 0], [15, 20, 0], [0, 0, 0],
                                [0, 0, 0]])


def test_shift_resample_hover_and_concatenate():
    """Shifting keeps the motion, resampling keeps positions, legs join in time order."""
    trajectory = sample_trajectory()
    later = trajectory.shifted(10.0)
    np.testing.assert_allclose(later.position_at(13.0), trajectory.position_at(3.0))
    fine = trajectory.resampled(0.3)
    assert np.diff(fine.t_s).max() <= 0.3 + 1e-12
    assert set(trajectory.t_s.tolist()) <= set(fine.t_s.tolist())
    times = np.linspace(-1.0, 5.0, 61)
    np.testing.assert_allclose(fine.position_at(times), trajectory.position_at(times),
                               atol=1e-12)
    wait = hover(trajectory.xyz_m[-1], 4.0, 5.0)
    joined = concatenate_trajectories([trajectory, wait, later])
    assert joined.end_s == later.end_s and len(joined.t_s) == 3 + 1 + 3
    np.testing.assert_allclose(joined.position_at(7.0), [30.0, 40.0, 10.0])
    np.testing.assert_allclose(joined.position_at(11.0), [0.0, 0.0, 5.0])
    with pytest.raises(ValueError, match="before the previous ends"):
        concatenate_trajectories([later, trajectory])
    with pytest.raises(ValueError, match="from where the previous ends"):
        concatenate_trajectories([trajectory, hover([1.0, 1.0, 1.0], 4.0, 1.0)])
    assert len(hover([1.0, 2.0, 3.0], 5.0, 0.0).t_s) == 1


def test_json_round_trip_is_exact(tmp_path):
    """to_json / from_json and save / load give back the same samples bit for bit."""
    rng = np.random.default_rng(3)
    trajectory = Trajectory(np.cumsum(rng.uniform(0.01, 2.0, 50)), rng.normal(0, 100, (50, 3)))
    again = Trajectory.from_json(json.loads(json.dumps(trajectory.to_json())))
    np.testing.assert_array_equal(again.t_s, trajectory.t_s)
    np.testing.assert_array_equal(again.xyz_m, trajectory.xyz_m)
    path = tmp_path / "leg.json"
    trajectory.save(path)
    loaded = Trajectory.load(path)
    np.testing.assert_array_equal(loaded.xyz_m, trajectory.xyz_m)
    assert set(json.loads(path.read_text())) == {"t_s", "xyz_m"}


@pytest.mark.parametrize(("data", "message"), [
    ({"t_s": [0, 1, 2, 3, 4, 4], "xyz_m": [[0, 0, 0]] * 6},
     "a.json: t_s must be increasing at index 5"),
    ({"t_s": [0, 1]}, "a.json: missing field xyz_m"),
    ({"t_s": [0, 1], "xyz_m": [[0, 0, 0]]}, "a.json: t_s has 2 entries but xyz_m has 1"),
    ({"t_s": [0, "x"], "xyz_m": [[0, 0, 0]] * 2}, r"a.json: t_s\[1\] must be a number"),
    ({"t_s": [0, 1], "xyz_m": [[0, 0, 0], [1, 2]]}, r"a.json: xyz_m\[1\] must be \[x, y, z\]"),
    ({"t_s": [0, math.inf], "xyz_m": [[0, 0, 0]] * 2}, r"a.json: t_s\[1\] must be finite"),
    ({"t_s": [], "xyz_m": []}, "a.json: t_s must be a non-empty list"),
    ({"t_s": "0 1", "xyz_m": []}, "a.json: t_s must be a list of numbers"),
    ([1, 2], "a.json: expected an object"),
])
def test_json_validation_names_source_and_field(data, message):
    """Bad JSON data raises a one-line InputError (a ValueError) naming source and field."""
    with pytest.raises(InputError, match=f"^{message}") as error:
        Trajectory.from_json(data, source="a.json")
    assert isinstance(error.value, ValueError) and "\n" not in str(error.value)


def test_load_reports_unreadable_files(tmp_path):
    """A missing file or broken JSON is an InputError naming the file."""
    with pytest.raises(InputError, match="nowhere.json: cannot read"):
        Trajectory.load(tmp_path / "nowhere.json")
    broken = tmp_path / "broken.json"
    broken.write_text("{\"t_s\": [0, 1")
    with pytest.raises(InputError, match="broken.json: not valid JSON"):
        Trajectory.load(broken)


def test_constructor_validates_and_freezes():
    """Direct construction checks the samples and keeps read-only copies."""
    with pytest.raises(ValueError, match="t_s must be increasing at index 1"):
        Trajectory(np.array([0.0, 0.0]), np.zeros((2, 3)))
    times = np.array([0.0, 1.0])
    trajectory = Trajectory(times, np.zeros((2, 3)))
    times[1] = 5.0
    assert trajectory.end_s == 1.0
    with pytest.raises(ValueError):
        trajectory.xyz_m[0, 0] = 1.0


def test_time_optimal_trajectory_follows_the_smooth_path():
    """From t = 0 at rest to the route's end: gaps <= max_dt, every arc sample, on the path."""
    trajectory = time_optimal_trajectory(ROUTE, None, PHANTOM, max_dt_s=1.0)
    path = smooth_corners(ROUTE, None)
    profile = time_optimal_profile(path.s, path.tangents, path.curvature, path.normals,
                                   PHANTOM)
    assert trajectory.t_s[0] == 0.0
    assert trajectory.duration_s == pytest.approx(profile.duration_s, rel=1e-12)
    np.testing.assert_array_equal(trajectory.xyz_m[[0, -1]], ROUTE[[0, -1]])
    assert np.all(np.diff(trajectory.t_s) > 0)
    assert np.diff(trajectory.t_s).max() <= 1.0 + 1e-9
    arc = np.isfinite(path.curvature) & (path.curvature > 0)
    kept = {tuple(point) for point in trajectory.xyz_m.tolist()}
    assert all(tuple(point) in kept for point in path.xyz[arc].tolist())
    dense = trajectory.position_at(np.linspace(0.0, trajectory.end_s, 4001))
    assert distance_to_polyline(dense, path.xyz).max() < 0.05
    # Timing: at each path sample's time the drone is at that sample.
    np.testing.assert_allclose(trajectory.position_at(profile.t), path.xyz, atol=0.5)
    assert trajectory.length_m == pytest.approx(path.length_m, rel=1e-3)


def test_time_optimal_trajectory_accelerations_stay_within_thrust():
    """Finite-difference accelerations of the samples keep |T| in [Tmin, Tmax] (2 % slack)."""
    trajectory = time_optimal_trajectory(ROUTE, None, PHANTOM, max_dt_s=0.5)
    dt = np.diff(trajectory.t_s)
    velocity = np.diff(trajectory.xyz_m, axis=0) / dt[:, None]
    accel = np.diff(velocity, axis=0) / (0.5 * (dt[1:] + dt[:-1]))[:, None]
    thrust = np.linalg.norm(accel + [0.0, 0.0, 9.81], axis=1)
    assert thrust.max() <= 16.0 * 1.02 and thrust.min() >= 9.0 * 0.98
    # Chords of arcs where speed and slope change together: 1 % slack on the speed limits.
    assert np.linalg.norm(velocity[:, :2], axis=1).max() <= 15.0 * 1.01
    assert velocity[:, 2].max() <= 6.0 * 1.01 and velocity[:, 2].min() >= -2.0 * 1.01


def test_sharp_corners_and_short_routes():
    """Blocked arcs make the flight stop at the corners; a single point is one sample."""
    trajectory = time_optimal_trajectory(ROUTE, lambda points: False, PHANTOM)
    for corner in ROUTE[1:-1]:
        (at_corner,) = np.flatnonzero(np.all(trajectory.xyz_m == corner, axis=1))
        # The samples 0.1 m before and after a stop are passed at under 2 m/s, so the mean
        # speed over those intervals is below 1 m/s.
        arrival = trajectory.t_s[at_corner]
        for moment in (arrival - 1e-9, arrival):
            assert np.linalg.norm(trajectory.velocity_at(moment)) < 1.0
        assert trajectory.t_s[at_corner + 1] - arrival > 0.1
    point = time_optimal_trajectory(np.array([[5.0, 5.0, 5.0]]), None, PHANTOM)
    assert point.duration_s == 0.0 and len(point.t_s) == 1
    with pytest.raises(ValueError, match="max_dt_s"):
        time_optimal_trajectory(ROUTE, None, PHANTOM, max_dt_s=0.0)
