"""Brute-force sampling oracle for the conflict tests, and checks that the oracle is right."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st

from mctp.geometry.flight.trajectory import Trajectory
from mctp.scenario.definition import ConflictRules

#: Offset step (s) of the sampled forbidden sets.
OFFSET_STEP_S = 0.05

#: Time step (s) of the sampling along the common flight time.
TIME_STEP_S = 0.01


def gauge(delta: np.ndarray, rules: ConflictRules) -> np.ndarray:
    """A distance that is <= separation_m exactly when ``delta (..., 3)`` conflicts."""
    if rules.shape == "cylinder":
        horizontal = np.hypot(delta[..., 0], delta[..., 1])
        scale = rules.separation_m / rules.vertical_separation_m
        return np.maximum(horizontal, np.abs(delta[..., 2]) * scale)
    return np.sqrt((delta ** 2).sum(axis=-1))


def max_gauge_rate(a: Trajectory, b: Trajectory, rules: ConflictRules) -> float:
    """An upper bound on how fast :func:`gauge` of ``a - b`` changes (m/s)."""
    speed = 0.0
    for t in (a, b):
        if t.t_s.shape[0] > 1:
            speed = speed + np.abs(np.diff(t.xyz_m, axis=0) / np.diff(t.t_s)[:, None]).max()
    scale = 1.0
    if rules.shape == "cylinder":
        scale = max(1.0, rules.separation_m / rules.vertical_separation_m)
    return float(np.sqrt(3.0) * speed * scale)


def sampled_gauge(a: Trajectory, b: Trajectory, offsets: np.ndarray, rules: ConflictRules,
                  time_step_s: float = TIME_STEP_S) -> np.ndarray:
    """Smallest sampled :func:`gauge` over the common flight time, per offset (inf: none).

    Times sampled: every ``time_step_s`` over ``a``'s span, both trajectories' sample
    times and the ends of the common window.
    """
    grid = np.arange(a.start_s, a.end_s, time_step_s)
    fixed = np.concatenate((grid, a.t_s))
    out = np.full(offsets.shape[0], np.inf)
    for first in range(0, offsets.shape[0], 64):
        d = offsets[first:first + 64, None]
        lo = np.maximum(a.start_s, b.start_s + d)
        hi = np.minimum(a.end_s, b.end_s + d)
        lo = np.where((lo > hi) & (lo - hi < 1e-9), hi, lo)  # rounding at the window ends
        times = np.concatenate((np.broadcast_to(fixed, (d.shape[0], fixed.shape[0])),
                                b.t_s[None, :] + d, lo, hi), axis=1)
        valid = (times >= lo) & (times <= hi)
        times = np.clip(times, lo, hi)
        values = gauge(a.position_at(times) - b.position_at(times - d), rules)
        out[first:first + 64] = np.where(valid, values, np.inf).min(axis=1)
    return out


def offset_grid(a: Trajectory, b: Trajectory, step_s: float = OFFSET_STEP_S) -> np.ndarray:
    """Offsets every ``step_s`` over the range where both can fly at once, ends included."""
    lo, hi = a.start_s - b.end_s, a.end_s - b.start_s
    return np.unique(np.concatenate((np.arange(lo, hi, step_s), [hi])))


def in_intervals(values: np.ndarray, intervals: np.ndarray, slack: float = 1e-9
                 ) -> np.ndarray:
    """Whether each value lies in one of the closed ``intervals`` (widened by ``slack``)."""
    values = np.asarray(values, dtype=float)
    if intervals.shape[0] == 0:
        return np.zeros(values.shape, dtype=bool)
    return ((values[..., None] >= intervals[:, 0] - slack)
            & (values[..., None] <= intervals[:, 1] + slack)).any(axis=-1)


def assert_offsets_match_sampling(a: Trajectory, b: Trajectory, intervals: np.ndarray,
                                  rules: ConflictRules) -> None:
    """Check exact forbidden offsets against dense sampling of offsets and times.

    No sampled conflicting offset outside the intervals (no miss); every sampled offset
    inside is conflicting within the time-sampling tolerance (none invented); at every
    interval end the sampled closest gauge is the separation (or the end is where the
    flight windows stop overlapping).
    """
    r = rules.separation_m
    tolerance = max_gauge_rate(a, b, rules) * TIME_STEP_S + 1e-6
    assert intervals.ndim == 2 and intervals.shape[1] == 2
    assert (intervals[:, 0] <= intervals[:, 1]).all()
    assert (intervals[1:, 0] > intervals[:-1, 1]).all(), "intervals overlap or are unsorted"
    offsets = offset_grid(a, b)
    sampled = sampled_gauge(a, b, offsets, rules)
    inside = in_intervals(offsets, intervals)
    missed = offsets[(sampled < r) & ~inside]
    assert missed.size == 0, f"conflicting offsets outside the intervals: {missed[:5]}"
    invented = offsets[inside & (sampled > r + tolerance)]
    assert invented.size == 0, f"offsets in the intervals that never conflict: {invented[:5]}"
    if intervals.shape[0]:
        ends = intervals.ravel()
        at_ends = sampled_gauge(a, b, ends, rules)
        assert (at_ends <= r + tolerance).all(), "an interval end is not in conflict"
        window_edge = np.isclose(ends, a.start_s - b.end_s, atol=1e-7) | np.isclose(
            ends, a.end_s - b.start_s, atol=1e-7)
        inner = ends[~window_edge][at_ends[~window_edge] < r - 1e-6]
        assert inner.size == 0, f"interval ends inside the conflict: {inner}"


@st.composite
def polylines(draw, max_segments: int = 4, max_duration_s: float = 6.0,
              reach_m: float = 60.0) -> Trajectory:
    """A random 3D polyline flown with random times; some segments level, some still."""
    n = draw(st.integers(1, max_segments)) + 1
    start_time = draw(st.floats(-5.0, 5.0))
    durations = [draw(st.floats(0.3, max_duration_s)) for _ in range(n - 1)]
    start = [draw(st.floats(-reach_m, reach_m)) for _ in range(3)]
    points = [np.array(start)]
    for _ in range(n - 1):
        kind = draw(st.sampled_from(("free", "level", "still", "vertical")))
        step = np.array([draw(st.floats(-reach_m, reach_m)) for _ in range(3)])
        if kind == "level":
            step[2] = 0.0
        elif kind == "still":
            step[:] = 0.0
        elif kind == "vertical":
            step[:2] = 0.0
        points.append(points[-1] + step)
    times = start_time + np.concatenate(([0.0], np.cumsum(durations)))
    return Trajectory(times, np.array(points))


def straight(start: list[float], end: list[float], t0: float, t1: float) -> Trajectory:
    """A straight flight from ``start`` at ``t0`` to ``end`` at ``t1``."""
    return Trajectory([t0, t1], [start, end])


def test_sampled_gauge_finds_a_head_on_meeting():
    """The oracle sees two drones meeting head-on at offset 0 and nothing far apart."""
    rules = ConflictRules()
    a = straight([-50, 0, 0], [50, 0, 0], 0.0, 10.0)
    b = straight([50, 0, 0], [-50, 0, 0], 0.0, 10.0)
    values = sampled_gauge(a, b, np.array([0.0, 25.0]), rules)
    assert values[0] < 1e-9
    assert values[1] == np.inf


def test_gauge_of_cylinder_needs_both_limits():
    """The cylinder gauge is within the separation only inside both limits."""
    rules = ConflictRules(shape="cylinder", separation_m=20.0, vertical_separation_m=10.0)
    deltas = np.array([[15.0, 0, 5.0], [15.0, 0, 12.0], [25.0, 0, 0.0]])
    assert (gauge(deltas, rules) <= 20.0).tolist() == [True, False, False]
