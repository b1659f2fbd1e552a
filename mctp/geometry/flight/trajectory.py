"""Trajectories sampled in time, and the time-optimal flight along a route.

A :class:`Trajectory` is a list of times and positions; between samples the position is
linear in time.  :func:`time_optimal_trajectory` rounds the corners of a route
(:func:`mctp.geometry.flight.smoothing.smooth_corners`), finds the time-optimal speed along it
(:func:`mctp.geometry.flight.kinematics.time_optimal_profile`) and samples the flight in time.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from numbers import Real
from os import PathLike
from pathlib import Path
from typing import Any

import numpy as np
from numba import njit

from mctp.errors import InputError
from mctp.geometry.flight.kinematics import KinematicLimits, squared_speeds_and_times
from mctp.geometry.flight.smoothing import ClearanceTest, smooth_samples


def _check_samples(t_s: np.ndarray, xyz_m: np.ndarray, source: str) -> None:
    """Raise :class:`InputError` naming ``source`` unless the samples make a trajectory."""
    if t_s.ndim != 1 or t_s.shape[0] < 1:
        raise InputError(f"{source}: t_s must be a non-empty list of times")
    if xyz_m.ndim != 2 or xyz_m.shape[1] != 3:
        raise InputError(f"{source}: xyz_m must be a list of [x, y, z] positions")
    if xyz_m.shape[0] != t_s.shape[0]:
        raise InputError(f"{source}: t_s has {t_s.shape[0]} entries but xyz_m has "
                         f"{xyz_m.shape[0]}")
    finite_t = np.isfinite(t_s)
    if not finite_t.all():
        index = int(np.argmin(finite_t))
        raise InputError(f"{source}: t_s[{index}] must be finite, got {t_s[index]!r}")
    finite_xyz = np.isfinite(xyz_m).all(axis=1)
    if not finite_xyz.all():
        index = int(np.argmin(finite_xyz))
        raise InputError(f"{source}: xyz_m[{index}] must be finite, got "
                         f"{xyz_m[index].tolist()}")
    increasing = np.diff(t_s) > 0.0
    if not increasing.all():
        raise InputError(f"{source}: t_s must be increasing at index "
                         f"{int(np.argmin(increasing)) + 1}")


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Positions sampled at strictly increasing times, linear in time in between.

    Parameters
    ----------
    t_s
        Sample times (s), strictly increasing, shape (n,) with n >= 1.
    xyz_m
        Positions (m), shape (n, 3).

    Raises
    ------
    InputError
        (a ``ValueError``) when the samples are not a trajectory.

    Notes
    -----
    The arrays are read-only copies; trajectories compare by identity.
    """

    t_s: np.ndarray
    xyz_m: np.ndarray

    def __post_init__(self) -> None:
        t_s = np.array(self.t_s, dtype=float)
        xyz_m = np.array(self.xyz_m, dtype=float)
        _check_samples(t_s, xyz_m, "trajectory")
        self._set_arrays(t_s, xyz_m)

    def _set_arrays(self, t_s: np.ndarray, xyz_m: np.ndarray) -> None:
        t_s.setflags(write=False)
        xyz_m.setflags(write=False)
        object.__setattr__(self, "t_s", t_s)
        object.__setattr__(self, "xyz_m", xyz_m)

    @classmethod
    def _trusted(cls, t_s: np.ndarray, xyz_m: np.ndarray) -> Trajectory:
        """Wrap arrays known to be valid and owned by nobody else, without checks."""
        trajectory = object.__new__(cls)
        trajectory._set_arrays(t_s, xyz_m)
        return trajectory

    @property
    def start_s(self) -> float:
        """Time of the first sample (s)."""
        return float(self.t_s[0])

    @property
    def end_s(self) -> float:
        """Time of the last sample (s)."""
        return float(self.t_s[-1])

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample (s)."""
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def length_m(self) -> float:
        """Length of the polyline through the samples (m)."""
        d = np.diff(self.xyz_m, axis=0)
        # numpy.linalg.norm(d, axis=1) to the bit, without its overhead (called per leg)
        return float(np.sqrt(np.add.reduce(d * d, axis=1)).sum())

    def _interval(self, t: np.ndarray) -> np.ndarray:
        """Index of the interval holding each time, clamped to the existing intervals."""
        return np.clip(np.searchsorted(self.t_s, t, side="right") - 1, 0,
                       max(self.t_s.shape[0] - 2, 0))

    def position_at(self, t: float | np.ndarray) -> np.ndarray:
        """Return the positions at the given times, held at the ends outside the samples.

        Parameters
        ----------
        t
            Time or times (s), any shape.

        Returns
        -------
        numpy.ndarray
            Positions (m), shape ``t.shape + (3,)``.
        """
        times = np.asarray(t, dtype=float)
        if self.t_s.shape[0] == 1:
            return np.broadcast_to(self.xyz_m[0], times.shape + (3,)).copy()
        index = self._interval(times)
        start = self.t_s[index]
        fraction = np.clip((times - start) / (self.t_s[index + 1] - start), 0.0, 1.0)
        before = self.xyz_m[index]
        return before + fraction[..., None] * (self.xyz_m[index + 1] - before)

    def velocity_at(self, t: float | np.ndarray) -> np.ndarray:
        """Return the velocities at the given times: that of the interval holding each.

        At a sample time the interval after it counts; outside ``[start_s, end_s)`` the
        velocity is zero.

        Parameters
        ----------
        t
            Time or times (s), any shape.

        Returns
        -------
        numpy.ndarray
            Velocities (m/s), shape ``t.shape + (3,)``.
        """
        times = np.asarray(t, dtype=float)
        if self.t_s.shape[0] == 1:
            return np.zeros(times.shape + (3,))
        index = self._interval(times)
        velocity = ((self.xyz_m[index + 1] - self.xyz_m[index])
                    / (self.t_s[index + 1] - self.t_s[index])[..., None])
        inside = (times >= self.t_s[0]) & (times < self.t_s[-1])
        return np.where(inside[..., None], velocity, 0.0)

    def shifted(self, dt_s: float) -> Trajectory:
        """Return the same motion ``dt_s`` seconds later."""
        return Trajectory._trusted(self.t_s + float(dt_s), self.xyz_m.copy())

    def resampled(self, max_dt_s: float) -> Trajectory:
        """Return the same motion with samples added so none are over ``max_dt_s`` apart."""
        max_dt = float(max_dt_s)
        if not (math.isfinite(max_dt) and max_dt > 0.0):
            raise ValueError(f"trajectory: max_dt_s must be positive, got {max_dt_s!r}")
        gaps = np.diff(self.t_s)
        pieces = np.maximum(np.ceil(gaps / max_dt).astype(np.int64), 1)
        if np.all(pieces == 1):
            return self
        interval = np.repeat(np.arange(gaps.shape[0]), pieces)
        first = np.cumsum(pieces) - pieces
        fraction = (np.arange(interval.shape[0]) - first[interval]) / pieces[interval]
        times = np.append(self.t_s[interval] + fraction * gaps[interval], self.t_s[-1])
        before = self.xyz_m[interval]
        xyz = np.vstack((before + fraction[:, None] * (self.xyz_m[interval + 1] - before),
                         self.xyz_m[-1:]))
        return Trajectory._trusted(times, xyz)

    def to_json(self) -> dict[str, list]:
        """Return ``{"t_s": [...], "xyz_m": [[x, y, z], ...]}``."""
        return {"t_s": self.t_s.tolist(), "xyz_m": self.xyz_m.tolist()}

    @classmethod
    def from_json(cls, data: Any, source: str = "trajectory") -> Trajectory:
        """Build a trajectory from the output of :meth:`to_json`, checking every field.

        Parameters
        ----------
        data
            Mapping with ``t_s`` (list of numbers) and ``xyz_m`` (list of ``[x, y, z]``).
        source
            Where the data came from (a file name), used in error messages.

        Raises
        ------
        InputError
            (a ``ValueError``) with a one-line message naming ``source`` and the field.
        """
        if not isinstance(data, Mapping):
            raise InputError(f"{source}: expected an object with fields t_s and xyz_m, got "
                             f"{type(data).__name__}")
        for field in ("t_s", "xyz_m"):
            if field not in data:
                raise InputError(f"{source}: missing field {field}")
        times = data["t_s"]
        positions = data["xyz_m"]
        if not isinstance(times, Sequence) or isinstance(times, str):
            raise InputError(f"{source}: t_s must be a list of numbers")
        if not isinstance(positions, Sequence) or isinstance(positions, str):
            raise InputError(f"{source}: xyz_m must be a list of [x, y, z] positions")
        for index, value in enumerate(times):
            if not _is_number(value):
                raise InputError(f"{source}: t_s[{index}] must be a number, got {value!r}")
        for index, value in enumerate(positions):
            if (not isinstance(value, Sequence) or isinstance(value, str) or len(value) != 3
                    or not all(_is_number(item) for item in value)):
                raise InputError(f"{source}: xyz_m[{index}] must be [x, y, z] numbers, "
                                 f"got {value!r}")
        t_s = np.array(times, dtype=float)
        xyz_m = np.array(positions, dtype=float).reshape(-1, 3)
        _check_samples(t_s, xyz_m, source)
        return cls._trusted(t_s, xyz_m)

    def save(self, path: str | PathLike[str]) -> None:
        """Write the trajectory as JSON (see :meth:`to_json`)."""
        Path(path).write_text(json.dumps(self.to_json(), separators=(",", ":")))

    @classmethod
    def load(cls, path: str | PathLike[str]) -> Trajectory:
        """Read a trajectory written by :meth:`save`.

        Raises
        ------
        InputError
            (a ``ValueError``) naming the file when it cannot be read or is not valid.
        """
        try:
            text = Path(path).read_text()
        except OSError as error:
            raise InputError(f"{path}: cannot read: {error.strerror or error}") from error
        try:
            data = json.loads(text)
        except json.JSONDecodeError as error:
            raise InputError(f"{path}: not valid JSON: {error.msg} at line "
                             f"{error.lineno}") from error
        return cls.from_json(data, source=str(path))


def _is_number(value: Any) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool)


def hover(xyz_m: Sequence[float] | np.ndarray, t0_s: float, duration_s: float) -> Trajectory:
    """Return a trajectory that stays at ``xyz_m`` from ``t0_s`` for ``duration_s``.

    A zero duration gives a single sample.
    """
    position = np.asarray(xyz_m, dtype=float).reshape(3)
    duration = float(duration_s)
    if not (math.isfinite(duration) and duration >= 0.0):
        raise ValueError(f"hover: duration_s must be non-negative, got {duration_s!r}")
    if duration == 0.0:
        return Trajectory(np.array([t0_s], dtype=float), position[None, :])
    return Trajectory(np.array([t0_s, t0_s + duration], dtype=float),
                      np.vstack((position, position)))


def concatenate_trajectories(trajectories: Iterable[Trajectory],
                             tolerance_m: float = 1e-6) -> Trajectory:
    """Join trajectories in time order into one.

    Each trajectory must start at or after the end of the previous one.  Where one starts
    exactly when the previous ends, it must start where that one ends (within
    ``tolerance_m``) and the repeated sample is dropped; a gap in time is flown in a
    straight line, a hover when the positions agree.

    Raises
    ------
    ValueError
        When the list is empty, a trajectory starts before the previous ends, or the
        position jumps.
    """
    parts = list(trajectories)
    if not parts:
        raise ValueError("concatenate trajectories: nothing to concatenate")
    times = [parts[0].t_s]
    positions = [parts[0].xyz_m]
    for number, (previous, part) in enumerate(zip(parts, parts[1:], strict=False), start=1):
        if part.start_s < previous.end_s:
            raise ValueError(f"concatenate trajectories: trajectory {number} starts at "
                             f"{part.start_s:g} s, before the previous ends at "
                             f"{previous.end_s:g} s")
        if part.start_s == previous.end_s:
            jump = float(np.linalg.norm(part.xyz_m[0] - previous.xyz_m[-1]))
            if jump > tolerance_m:
                raise ValueError(f"concatenate trajectories: trajectory {number} starts "
                                 f"{jump:g} m from where the previous ends, at the same time")
            times.append(part.t_s[1:])
            positions.append(part.xyz_m[1:])
        else:
            times.append(part.t_s)
            positions.append(part.xyz_m)
    return Trajectory._trusted(np.concatenate(times), np.concatenate(positions))


@njit(cache=True, error_model="numpy")
def _sample_in_time(xyz: np.ndarray, s: np.ndarray, curvature: np.ndarray,
                    speed: np.ndarray, times: np.ndarray,
                    max_dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Pick the profile samples a linear-in-time trajectory needs and fill long gaps.

    Kept: the ends, every sample on or at the end of an arc or at a stop, and every
    sample next to an interval where the speed changes.  Skipped samples lie on a straight
    flown at constant speed, so they are exactly on the line between the kept ones.
    Gaps over ``max_dt`` get evenly timed samples (with the constant acceleration of the
    interval when the gap is a single interval).
    """
    n = times.shape[0]
    kept = np.empty(n, dtype=np.int64)
    count = 0
    for i in range(n):
        needed = i == 0 or i == n - 1 or curvature[i] > 0.0
        if not needed:
            tolerance = 1e-9 * (1.0 + speed[i])
            needed = (abs(speed[i + 1] - speed[i]) > tolerance
                      or abs(speed[i] - speed[i - 1]) > tolerance)
        if needed and (count == 0 or times[i] > times[kept[count - 1]]):
            kept[count] = i
            count += 1
    if count > 1 and kept[count - 1] != n - 1 and times[n - 1] >= times[kept[count - 1]]:
        kept[count - 1] = n - 1  # the last sample repeats a stop: end on the last one
    total = count
    for q in range(1, count):
        gap = times[kept[q]] - times[kept[q - 1]]
        if gap > max_dt:
            total += math.ceil(gap / max_dt) - 1
    out_t = np.empty(total)
    out_xyz = np.empty((total, 3))
    index = 0
    for q in range(count):
        current = kept[q]
        if q > 0:
            previous = kept[q - 1]
            gap = times[current] - times[previous]
            if gap > max_dt:
                pieces = math.ceil(gap / max_dt)
                length = s[current] - s[previous]
                single = current == previous + 1 and length > 0.0
                accel = 0.0
                if single:
                    accel = (speed[current] ** 2 - speed[previous] ** 2) / (2.0 * length)
                for p in range(1, pieces):
                    elapsed = gap * p / pieces
                    if single:
                        travelled = speed[previous] * elapsed + 0.5 * accel * elapsed ** 2
                        fraction = min(max(travelled / length, 0.0), 1.0)
                    else:
                        fraction = p / pieces
                    out_t[index] = times[previous] + elapsed
                    for axis in range(3):
                        out_xyz[index, axis] = xyz[previous, axis] + fraction * (
                            xyz[current, axis] - xyz[previous, axis])
                    index += 1
        out_t[index] = times[current]
        for axis in range(3):
            out_xyz[index, axis] = xyz[current, axis]
        index += 1
    return out_t, out_xyz


def time_optimal_trajectory(route_xyz: np.ndarray, is_clear: ClearanceTest | None,
                            limits: KinematicLimits, max_dt_s: float = 1.0, *,
                            max_tangent_m: float = 20.0,
                            arc_step_m: float = 1.0) -> Trajectory:
    """Return the time-optimal flight along a route, from rest to rest, starting at t = 0.

    The corners are rounded with :func:`~mctp.geometry.flight.smoothing.smooth_corners`, the
    speed is :func:`~mctp.geometry.flight.kinematics.time_optimal_profile` and the flight is
    sampled so that consecutive samples are at most ``max_dt_s`` apart, every arc sample
    is kept, and, between samples, linear interpolation stays on the straight parts.

    Parameters
    ----------
    route_xyz
        Route polyline (k, 3) in metres.
    is_clear
        Collision test for the arcs, see :func:`~mctp.geometry.flight.smoothing.smooth_corners`.
    limits
        Kinematic limits.
    max_dt_s
        Largest time between samples (s).
    max_tangent_m, arc_step_m
        Passed to :func:`~mctp.geometry.flight.smoothing.smooth_corners`.

    Returns
    -------
    Trajectory
        The flight.
    """
    max_dt = float(max_dt_s)
    if not (math.isfinite(max_dt) and max_dt > 0.0):
        raise ValueError(f"time-optimal trajectory: max_dt_s must be positive, got "
                         f"{max_dt_s!r}")
    xyz, s, tangents, curvature, normals, _, _ = smooth_samples(
        route_xyz, is_clear, max_tangent_m, arc_step_m, 3, 20.0)
    squared, times = squared_speeds_and_times(s, tangents, curvature, normals, limits)
    sample_t, sample_xyz = _sample_in_time(xyz, s, curvature, np.sqrt(squared), times,
                                           max_dt)
    return Trajectory._trusted(sample_t, sample_xyz)
