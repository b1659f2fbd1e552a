"""Kinematic limits of a multirotor and time-optimal speed profiles along a fixed path.

The drone model is a point mass ``m`` driven by a thrust vector ``T = m (a + g z_hat)``
whose magnitude lies between ``thrust_min_n`` and ``thrust_max_n``; speed has separate
horizontal, climb and descent limits.  The maximum-thrust bound is the ball
``|a + g z_hat| <= Tmax / m``; the minimum-thrust bound is replaced by its convex inner
approximation ``a_z + g >= Tmin / m`` (the vertical component alone carries the minimum
thrust, so ``|T| >= Tmin`` holds).

Along a path sampled at arc lengths ``s_i`` with unit tangent ``u_i``, curvature
``kappa_i`` and unit normal ``n_i`` (towards the centre of curvature) the acceleration at
squared speed ``b = v^2`` and tangential acceleration ``a_t`` is ``a_t u + b kappa n``.
Because ``u`` and ``n`` are orthogonal unit vectors, in the plane of ``(a_t, y = b kappa)``
the thrust ball is the disk

    (a_t + g u_z)^2 + (y + g n_z)^2 <= (Tmax/m)^2 - g^2 (1 - u_z^2 - n_z^2)

and the vertical bound the half-plane ``u_z a_t + n_z y >= -(g - Tmin/m)``; every bound
below is where a line meets a circle (a quadratic) or a line.

Discretisation: the tangential acceleration is constant on each interval,
``a_i = (b_{i+1} - b_i) / (2 ds_i)``, and must be feasible at both ends of its interval.
At the far end of the direction of travel of a pass the condition is implicit (it
involves the unknown ``b``) and is solved exactly, which keeps the passes stable where a
limit depends steeply on the speed, as over a crest where the vertical bound binds.  At
the near end the condition is replaced by its monotone hull: the far ``b`` may be as high
as from any lower start; this equals the plain condition except where a higher speed
forces a smaller acceleration, and there the speed hardly changes between samples.  With
these bounds, each monotone in its argument, the forward-backward pass on ``b`` finds the
exact optimum of the discretised problem (``time_optimal_profile_convex`` solves the
same problem with cvxpy).  A sample with infinite curvature is a stop point (a sharp
corner): the speed there is zero.
"""

from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

#: The drone's acceleration limits as the compiled passes take them (m/s^2): the largest
#: specific thrust, gravity and the largest downward acceleration.
_Thrust = namedtuple("_Thrust", ["thrust", "gravity", "max_down"])

#: The samples as the compiled passes take them: the intervals' lengths ``ds``
#: (n - 1,) and, per sample, the unit tangent's and the unit normal's vertical parts and
#: the curvature that loads the thrust (n,).
_Constraints = namedtuple("_Constraints", ["ds", "tangent_z", "normal_z", "curvature"])

_LIMIT_FIELDS = ("v_horizontal", "v_up", "v_down", "mass_kg", "thrust_min_n", "thrust_max_n")


@dataclass(frozen=True)
class KinematicLimits:
    """Speed and thrust limits of a multirotor.

    Parameters
    ----------
    v_horizontal
        Maximum horizontal speed (m/s).
    v_up
        Maximum climb rate (m/s).
    v_down
        Maximum descent rate (m/s).
    mass_kg
        Mass (kg).
    thrust_min_n
        Minimum thrust magnitude (N); must be below the weight.
    thrust_max_n
        Maximum thrust magnitude (N); must exceed the weight.
    gravity
        Gravitational acceleration (m/s^2).
    """

    v_horizontal: float
    v_up: float
    v_down: float
    mass_kg: float
    thrust_min_n: float
    thrust_max_n: float
    gravity: float = 9.81

    def __post_init__(self) -> None:
        for name in (*_LIMIT_FIELDS, "gravity"):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                raise ValueError(f"kinematic limits: {name} must be finite, got {value!r}")
            lowest_ok = 0.0 if name == "thrust_min_n" else math.nextafter(0.0, 1.0)
            if value < lowest_ok:
                sign = "non-negative" if name == "thrust_min_n" else "positive"
                raise ValueError(f"kinematic limits: {name} must be {sign}, got {value:g}")
            object.__setattr__(self, name, value)
        weight = self.mass_kg * self.gravity
        if self.thrust_max_n <= weight:
            raise ValueError(f"kinematic limits: thrust_max_n must exceed the weight "
                             f"{weight:.3f} N, got {self.thrust_max_n:g}")
        if self.thrust_min_n >= weight:
            raise ValueError(f"kinematic limits: thrust_min_n must be below the weight "
                             f"{weight:.3f} N, got {self.thrust_min_n:g}")

    @classmethod
    def from_uav(cls, uav: Any) -> KinematicLimits:
        """Read the limits from any object with the attributes of the project's ``UavModel``.

        Parameters
        ----------
        uav
            Object with attributes ``v_horizontal``, ``v_up``, ``v_down``, ``mass_kg``,
            ``thrust_min_n`` and ``thrust_max_n``.

        Returns
        -------
        KinematicLimits
            The limits, with standard gravity.
        """
        missing = [name for name in _LIMIT_FIELDS if not hasattr(uav, name)]
        if missing:
            raise ValueError(f"kinematic limits: {type(uav).__name__} has no "
                             f"{', '.join(missing)}")
        return cls(**{name: getattr(uav, name) for name in _LIMIT_FIELDS})

    @property
    def max_specific_thrust(self) -> float:
        """Maximum thrust per unit mass, ``Tmax / m`` (m/s^2)."""
        return self.thrust_max_n / self.mass_kg

    @property
    def min_specific_thrust(self) -> float:
        """Minimum thrust per unit mass, ``Tmin / m`` (m/s^2)."""
        return self.thrust_min_n / self.mass_kg

    @property
    def max_horizontal_acceleration(self) -> float:
        """Maximum acceleration in level flight, ``sqrt((Tmax/m)^2 - g^2)`` (m/s^2)."""
        return math.sqrt(self.max_specific_thrust**2 - self.gravity**2)

    @property
    def max_up_acceleration(self) -> float:
        """Maximum upward acceleration, ``Tmax/m - g`` (m/s^2)."""
        return self.max_specific_thrust - self.gravity

    @property
    def max_down_acceleration(self) -> float:
        """Maximum downward acceleration, ``g - Tmin/m`` (m/s^2)."""
        return self.gravity - self.min_specific_thrust


def min_link_time(dxy: np.ndarray | float, dz: np.ndarray | float,
                  limits: KinematicLimits) -> np.ndarray | float:
    """Return the minimum time of straight links under the speed limits alone.

    This is the speed-limit bound ``max(dxy / v_horizontal, dz / v_up if dz > 0,
    -dz / v_down if dz < 0)``; accelerations are ignored.

    Parameters
    ----------
    dxy
        Horizontal lengths of the links (m), any shape.
    dz
        Height changes of the links (m), broadcastable with ``dxy``.
    limits
        Kinematic limits.

    Returns
    -------
    numpy.ndarray or float
        Times (s), of the broadcast shape; a float for scalar input.
    """
    horizontal = np.abs(np.asarray(dxy, dtype=float))
    vertical = np.asarray(dz, dtype=float)
    vertical_time = np.where(vertical > 0.0, vertical / limits.v_up, -vertical / limits.v_down)
    time = np.maximum(horizontal / limits.v_horizontal, vertical_time)
    return float(time) if time.ndim == 0 else time


@dataclass(frozen=True, eq=False)
class SpeedProfile:
    """Speed along a path as a function of arc length, with the times at the samples.

    Parameters
    ----------
    s
        Arc length of the samples (m), non-decreasing, shape (n,).
    v
        Speed at the samples (m/s), shape (n,).
    t
        Time at the samples (s), starting at 0, shape (n,); the tangential acceleration
        is constant between samples, so an interval takes ``2 ds / (v_i + v_{i+1})``.

    Notes
    -----
    The arrays are read-only; profiles compare by identity.
    """

    s: np.ndarray
    v: np.ndarray
    t: np.ndarray

    def __post_init__(self) -> None:
        arrays = [np.array(getattr(self, name), dtype=float) for name in ("s", "v", "t")]
        if any(array.ndim != 1 or array.shape != arrays[0].shape for array in arrays):
            raise ValueError("speed profile: s, v and t must be 1-D arrays of one length")
        for name, array in zip(("s", "v", "t"), arrays, strict=True):
            array.setflags(write=False)
            object.__setattr__(self, name, array)

    @classmethod
    def _trusted(cls, s: np.ndarray, v: np.ndarray, t: np.ndarray) -> SpeedProfile:
        """Wrap fresh arrays known to be consistent, without copies or checks."""
        profile = object.__new__(cls)
        for name, value in (("s", s), ("v", v), ("t", t)):
            value.setflags(write=False)
            object.__setattr__(profile, name, value)
        return profile

    @property
    def duration_s(self) -> float:
        """Time from the first to the last sample (s)."""
        return float(self.t[-1] - self.t[0])

    @property
    def tangential_acceleration(self) -> np.ndarray:
        """Constant tangential acceleration on each interval (m/s^2), shape (n-1,).

        Intervals of zero length (repeated samples at a stop) have zero acceleration.
        """
        ds = np.diff(self.s)
        db = np.diff(self.v**2)
        return np.divide(db, 2.0 * ds, out=np.zeros_like(ds), where=ds > 0.0)


@dataclass(frozen=True, eq=False)
class _PathConstraints:
    """Per-sample quantities that the constraints depend on (see the module docstring)."""

    ds: np.ndarray          # (n-1,) interval lengths
    tangents: np.ndarray    # (n, 3) unit tangents
    curvature: np.ndarray   # (n,) curvature, 0 at stops
    normals: np.ndarray     # (n, 3) unit normals orthogonal to the tangents, 0 where straight
    speed_cap_sq: np.ndarray  # (n,) squared speed limit from the speed limits and stops


def _path_constraints(s: np.ndarray, tangents: np.ndarray, curvature: np.ndarray,
                      normals: np.ndarray, limits: KinematicLimits) -> _PathConstraints:
    """Validate a sampled path and derive what the constraints need."""
    s = np.asarray(s, dtype=float)
    tangents = np.asarray(tangents, dtype=float)
    curvature = np.asarray(curvature, dtype=float)
    normals = np.asarray(normals, dtype=float)
    n = s.shape[0] if s.ndim == 1 else -1
    if n < 1 or tangents.shape != (n, 3) or curvature.shape != (n,) or normals.shape != (n, 3):
        raise ValueError("speed profile: need s (n,), tangents (n, 3), curvature (n,) and "
                         f"normals (n, 3) with n >= 1; got {s.shape}, {tangents.shape}, "
                         f"{curvature.shape}, {normals.shape}")
    ds = np.diff(s)
    if not np.all(np.isfinite(s)) or np.any(ds < 0.0):
        raise ValueError("speed profile: s must be finite and non-decreasing")
    if np.any(np.isnan(curvature)) or np.any(curvature < 0.0):
        raise ValueError("speed profile: curvature must be non-negative (inf marks a stop)")
    tangent_norm = np.linalg.norm(tangents, axis=1)
    if not np.all(tangent_norm > 1e-12):
        raise ValueError("speed profile: tangents must be non-zero")
    unit_tangents = tangents / tangent_norm[:, None]
    is_stop = np.isinf(curvature)
    curved = (curvature > 0.0) & ~is_stop
    # Keep only the part of the normal orthogonal to the tangent, as a unit vector.
    normal_part = normals - np.sum(normals * unit_tangents, axis=1)[:, None] * unit_tangents
    normal_norm = np.linalg.norm(normal_part, axis=1)
    if np.any(curved & ~(normal_norm > 1e-9)):
        raise ValueError("speed profile: curved samples need a normal not along the tangent")
    unit_normals = np.zeros_like(normal_part)
    unit_normals[curved] = normal_part[curved] / normal_norm[curved, None]
    effective_curvature = np.where(curved, curvature, 0.0)

    horizontal = np.hypot(unit_tangents[:, 0], unit_tangents[:, 1])
    vertical = unit_tangents[:, 2]
    with np.errstate(divide="ignore"):
        cap = np.minimum(np.where(horizontal > 0.0, limits.v_horizontal / horizontal, np.inf),
                         np.where(vertical > 0.0, limits.v_up / vertical,
                                  np.where(vertical < 0.0, limits.v_down / -vertical, np.inf)))
    cap_sq = np.where(is_stop, 0.0, cap * cap)
    return _PathConstraints(ds, unit_tangents, effective_curvature, unit_normals, cap_sq)


@njit(cache=True, error_model="numpy")
def _max_lateral(tangent_z: float, normal_z: float, drone: _Thrust) -> float:
    """Largest ``y = b kappa`` for which some tangential acceleration is feasible."""
    thrust, gravity, max_down = drone
    centre_a = -gravity * tangent_z
    centre_y = -gravity * normal_z
    radius = math.sqrt(thrust * thrust - gravity * gravity * (1.0 - tangent_z * tangent_z
                                                              - normal_z * normal_z))
    top_y = centre_y + radius
    norm_sq = tangent_z * tangent_z + normal_z * normal_z
    if norm_sq < 1e-24 or tangent_z * centre_a + normal_z * top_y >= -max_down:
        return top_y
    # The top of the disk violates the half-plane: the maximum lies on its boundary line
    # tangent_z a + normal_z y = -max_down; walk along it from its point nearest the origin.
    norm = math.sqrt(norm_sq)
    base_a = -max_down * tangent_z / norm_sq
    base_y = -max_down * normal_z / norm_sq
    step_a = -normal_z / norm
    step_y = tangent_z / norm
    rel_a = base_a - centre_a
    rel_y = base_y - centre_y
    quad_b = rel_a * step_a + rel_y * step_y
    disc = quad_b * quad_b - (rel_a * rel_a + rel_y * rel_y - radius * radius)
    root = math.sqrt(max(disc, 0.0))
    return base_y + max((-quad_b - root) * step_y, (-quad_b + root) * step_y)


@njit(cache=True, error_model="numpy")
def _reach(known: float, double_ds: float, curvature: float, tangent_z: float,
           normal_z: float, limit: float, drone: _Thrust) -> float:
    """Largest squared speed ``b`` at the far end of an interval, given ``known`` at the other.

    Forward, the interval's acceleration ``a = (b - known) / (2 ds)`` may not exceed the
    largest one feasible at the far sample at squared speed ``b``.  Backward, pass
    ``-tangent_z``: in the mirrored coordinate ``-a`` the condition reads the same, and
    says the acceleration may not fall below the smallest one feasible at the far sample.
    In the ``(a, y = kappa b)`` plane the point moves right and up as ``b`` grows; the
    answer is where it leaves the part of the plane left of the feasible set (the thrust
    disk and the vertical half-plane), capped at ``limit``, the lateral and speed limit.
    """
    thrust, gravity, max_down = drone
    best = limit
    centre_a = -gravity * tangent_z
    centre_y = -gravity * normal_z
    radius_sq = thrust * thrust - gravity * gravity * (1.0 - tangent_z * tangent_z
                                                       - normal_z * normal_z)
    # Where the line a = (b - known) / (2 ds), y = kappa b leaves the disk, if that is
    # on its right half (leaving on the left half, it stays left of the disk).
    start_a = -known / double_ds - centre_a
    quad_a = 1.0 / (double_ds * double_ds) + curvature * curvature
    quad_b = start_a / double_ds - curvature * centre_y
    quad_c = start_a * start_a + centre_y * centre_y - radius_sq
    disc = quad_b * quad_b - quad_a * quad_c
    if disc > 0.0:
        leaving = (-quad_b + math.sqrt(disc)) / quad_a
        if (leaving - known) / double_ds >= centre_a:
            best = min(best, leaving)
    # A descending tangent turns the vertical bound into an upper bound on a.
    if tangent_z < 0.0:
        slope = tangent_z / double_ds + normal_z * curvature
        if slope < 0.0:
            best = min(best, (tangent_z * known / double_ds - max_down) / slope)
    return max(best, 0.0)


@njit(cache=True, error_model="numpy")
def _step_from(known: float, double_ds: float, curvature: float, tangent_z: float,
               normal_z: float, drone: _Thrust) -> float:
    """Squared speed after an interval at the largest acceleration feasible at its start.

    ``known + 2 ds a_max(known)``; pass ``-tangent_z`` for the backward direction (then
    the result is ``known - 2 ds a_min(known)``).
    """
    thrust, gravity, max_down = drone
    lateral = curvature * known + gravity * normal_z
    room = (thrust * thrust - gravity * gravity * (1.0 - tangent_z * tangent_z
                                                   - normal_z * normal_z)
            - lateral * lateral)
    accel = -gravity * tangent_z + math.sqrt(max(room, 0.0))
    if tangent_z < 0.0:
        accel = min(accel, (max_down + normal_z * curvature * known) / -tangent_z)
    return known + double_ds * accel


@njit(cache=True, error_model="numpy")
def _explicit_reach(known: float, reached: float, double_ds: float, curvature: float,
                    tangent_z: float, normal_z: float, drone: _Thrust) -> float:
    """Largest :func:`_step_from` over starting values up to ``known`` (``reached``: the
    step from ``known`` itself, which the caller has).

    Where a higher speed at the start forces a smaller acceleration (a limit that depends
    steeply on the speed), starting slower can end faster; bounding the far end by the
    best start keeps the bound monotone in ``known``, so the passes stay exact and
    stable.  The step is concave in the start value: golden-section search.
    """
    args = (double_ds, curvature, tangent_z, normal_z, drone)
    nudge = 1e-7 * (1.0 + known)
    if known <= nudge or _step_from(known - nudge, *args) <= reached:
        return reached
    ratio = 0.6180339887498949
    left, right = 0.0, known
    inner_left = right - ratio * right
    inner_right = ratio * right
    value_left = _step_from(inner_left, *args)
    value_right = _step_from(inner_right, *args)
    for _ in range(40):
        if value_left < value_right:
            left, inner_left, value_left = inner_left, inner_right, value_right
            inner_right = left + ratio * (right - left)
            value_right = _step_from(inner_right, *args)
        else:
            right, inner_right, value_right = inner_right, inner_left, value_left
            inner_left = right - ratio * (right - left)
            value_left = _step_from(inner_left, *args)
    return max(reached, value_left, value_right)


@njit(cache=True, error_model="numpy")
def _forward_bound(known: float, limit: float, i: int, path: _Constraints,
                   drone: _Thrust) -> float:
    """Bound on ``b_{i+1}`` given ``b_i = known``: both ends of interval ``i`` checked.

    :func:`_explicit_reach` is never below the plain step from ``known``
    (:func:`_step_from`): when the far end's bound is not above that step, it is the
    answer, and the search for the best start is skipped (the same bound, sooner).
    """
    ds, tangent_z, normal_z, curvature = path
    double_ds = 2.0 * ds[i]
    implicit = _reach(known, double_ds, curvature[i + 1], tangent_z[i + 1], normal_z[i + 1],
                      limit, drone)
    step = _step_from(known, double_ds, curvature[i], tangent_z[i], normal_z[i], drone)
    if implicit <= step:
        return max(implicit, 0.0)
    bound = min(implicit, _explicit_reach(known, step, double_ds, curvature[i], tangent_z[i],
                                          normal_z[i], drone))
    return max(bound, 0.0)


@njit(cache=True, error_model="numpy")
def _backward_bound(known: float, limit: float, i: int, path: _Constraints,
                    drone: _Thrust) -> float:
    """Bound on ``b_i`` given ``b_{i+1} = known``: both ends of interval ``i`` checked
    (the search skipped as in :func:`_forward_bound`)."""
    ds, tangent_z, normal_z, curvature = path
    double_ds = 2.0 * ds[i]
    implicit = _reach(known, double_ds, curvature[i], -tangent_z[i], normal_z[i], limit,
                      drone)
    step = _step_from(known, double_ds, curvature[i + 1], -tangent_z[i + 1],
                      normal_z[i + 1], drone)
    if implicit <= step:
        return max(implicit, 0.0)
    bound = min(implicit, _explicit_reach(known, step, double_ds, curvature[i + 1],
                                          -tangent_z[i + 1], normal_z[i + 1], drone))
    return max(bound, 0.0)


@njit(cache=True, error_model="numpy")
def _forward_backward(path: _Constraints, cap_sq: np.ndarray, drone: _Thrust,
                      start_sq: float, end_sq: float) -> tuple[np.ndarray, np.ndarray]:
    """Time-optimal squared speeds and sample times (see the module docstring).

    From the limit curve, a forward pass lowers each squared speed to what the one before
    can reach, a backward pass to what the one after can be reached from.  Every step
    keeps a bound that the optimum obeys, so the passes end at the optimum; another
    sweep runs only if the backward pass broke an interval's forward condition.
    """
    ds, tangent_z, normal_z, curvature = path
    n = cap_sq.shape[0]
    squared = np.empty(n)
    for i in range(n):
        squared[i] = cap_sq[i]
        if curvature[i] > 0.0:
            lateral = _max_lateral(tangent_z[i], normal_z[i], drone)
            squared[i] = min(squared[i], max(lateral, 0.0) / curvature[i])
    squared[0] = min(squared[0], start_sq)
    squared[n - 1] = min(squared[n - 1], end_sq)
    for _ in range(50):
        for i in range(n - 1):
            if ds[i] > 0.0:
                squared[i + 1] = _forward_bound(squared[i], squared[i + 1], i, path, drone)
            else:
                squared[i + 1] = min(squared[i + 1], squared[i])
        broken = False
        for i in range(n - 2, -1, -1):
            if ds[i] <= 0.0:
                squared[i] = min(squared[i], squared[i + 1])
                continue
            top = squared[i]
            lowered = _backward_bound(squared[i + 1], top, i, path, drone)
            if lowered >= top:
                continue
            squared[i] = lowered
            end = squared[i + 1]
            if _forward_bound(lowered, end, i, path, drone) >= end * (1.0 - 1e-12) - 1e-12:
                continue
            # Slowing at the start makes the end too fast to reach: alternating the two
            # bounds would creep down to where they agree, so bisect for that end speed.
            low, high = 0.0, end
            for _ in range(60):
                middle = 0.5 * (low + high)
                start = _backward_bound(middle, top, i, path, drone)
                if _forward_bound(start, middle, i, path, drone) >= middle * (1.0 - 1e-12):
                    low = middle
                else:
                    high = middle
            squared[i + 1] = low
            squared[i] = _backward_bound(low, top, i, path, drone)
            # The slower end may break the next interval's forward condition.
            broken = True
        if not broken:
            break
    times = np.empty(n)
    times[0] = 0.0
    for i in range(n - 1):
        if ds[i] > 0.0:
            times[i + 1] = times[i] + 2.0 * ds[i] / (math.sqrt(squared[i])
                                                     + math.sqrt(squared[i + 1]))
        else:
            times[i + 1] = times[i]
    return squared, times


_PROFILE_ERRORS = {
    1: "s must be finite and non-decreasing",
    2: "tangents must be finite and non-zero",
    3: "curvature must be non-negative (inf marks a stop)",
    4: "curved samples need a finite normal not along the tangent",
    5: "the speed is zero along a stretch of positive length",
}


@njit(cache=True, error_model="numpy")
def _solve_profile(s: np.ndarray, tangents: np.ndarray, curvature: np.ndarray,
                   normals: np.ndarray, speeds: tuple, drone: _Thrust, start_sq: float,
                   end_sq: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Validate the samples, derive their constraints and run the forward-backward pass.

    ``speeds`` are the speed limits ``v_horizontal, v_up, v_down``. Returns the squared
    speeds, the sample times and an error code (0 when fine; the others are the keys of
    ``_PROFILE_ERRORS``).
    """
    v_horizontal, v_up, v_down = speeds
    n = s.shape[0]
    ds = np.empty(max(n - 1, 0))
    tangent_z = np.empty(n)
    normal_z = np.empty(n)
    lateral_curvature = np.empty(n)
    cap_sq = np.empty(n)
    empty = np.empty(0)
    for i in range(n):
        if not math.isfinite(s[i]) or (i > 0 and not s[i] >= s[i - 1]):
            return empty, empty, 1
        if i > 0:
            ds[i - 1] = s[i] - s[i - 1]
        ux, uy, uz = tangents[i, 0], tangents[i, 1], tangents[i, 2]
        length = math.sqrt(ux * ux + uy * uy + uz * uz)
        if not (length > 1e-12 and math.isfinite(length)):
            return empty, empty, 2
        ux, uy, uz = ux / length, uy / length, uz / length
        tangent_z[i] = uz
        normal_z[i] = lateral_curvature[i] = 0.0
        kappa = curvature[i]
        if not kappa >= 0.0:
            return empty, empty, 3
        horizontal = math.sqrt(ux * ux + uy * uy)
        cap = math.inf
        if horizontal > 0.0:
            cap = v_horizontal / horizontal
        if uz > 0.0:
            cap = min(cap, v_up / uz)
        elif uz < 0.0:
            cap = min(cap, v_down / -uz)
        cap_sq[i] = cap * cap
        if math.isinf(kappa):
            cap_sq[i] = 0.0
        elif kappa > 0.0:
            # The part of the normal orthogonal to the tangent, as a unit vector.
            nx, ny, nz = normals[i, 0], normals[i, 1], normals[i, 2]
            along = nx * ux + ny * uy + nz * uz
            nx, ny, nz = nx - along * ux, ny - along * uy, nz - along * uz
            normal_length = math.sqrt(nx * nx + ny * ny + nz * nz)
            if not (normal_length > 1e-9 and math.isfinite(normal_length)):
                return empty, empty, 4
            normal_z[i] = nz / normal_length
            lateral_curvature[i] = kappa
    squared, times = _forward_backward(_Constraints(ds, tangent_z, normal_z, lateral_curvature),
                                       cap_sq, drone, start_sq, end_sq)
    if n > 0 and not math.isfinite(times[n - 1]):
        return empty, empty, 5
    return squared, times, 0


def _check_boundary_speed(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"speed profile: {name} must be a non-negative number, got {value!r}")
    return value


def _as_samples(s: np.ndarray, tangents: np.ndarray, curvature: np.ndarray,
                normals: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The sample arrays as contiguous float arrays of checked shapes.

    The arrays are also writable, so that the compiled code sees one array type.
    """
    s = np.require(s, dtype=float, requirements="CW")
    tangents = np.require(tangents, dtype=float, requirements="CW")
    curvature = np.require(curvature, dtype=float, requirements="CW")
    normals = np.require(normals, dtype=float, requirements="CW")
    n = s.shape[0] if s.ndim == 1 else -1
    if n < 1 or tangents.shape != (n, 3) or curvature.shape != (n,) or normals.shape != (n, 3):
        raise ValueError("speed profile: need s (n,), tangents (n, 3), curvature (n,) and "
                         f"normals (n, 3) with n >= 1; got {s.shape}, {tangents.shape}, "
                         f"{curvature.shape}, {normals.shape}")
    return s, tangents, curvature, normals


def time_optimal_profile(s: np.ndarray, tangents: np.ndarray, curvature: np.ndarray,
                         normals: np.ndarray, limits: KinematicLimits, v_start: float = 0.0,
                         v_end: float = 0.0) -> SpeedProfile:
    """Return the time-optimal speed profile along a fixed sampled path.

    Forward-backward pass on the squared speed with a constant tangential acceleration
    between samples; at each sample the allowed acceleration comes from intersecting the
    acceleration line ``a_t u + v^2 kappa n`` with the thrust ball and the vertical bound,
    and the speed is capped by the speed limits and by lateral feasibility.  The
    acceleration of an interval must be feasible at both of its ends (the module
    docstring says exactly how); the result is the optimum of that discretised problem.

    Parameters
    ----------
    s
        Arc length of the samples (m), non-decreasing, shape (n,).  A repeated value
        (a zero-length interval) lets the tangent jump, as at a sharp corner.
    tangents
        Tangents (n, 3); normalised here.
    curvature
        Curvature (1/m), shape (n,); 0 on straights, ``inf`` at a stop point.
    normals
        Normals towards the centre of curvature (n, 3); made unit and orthogonal to the
        tangent here; ignored where the curvature is 0 or infinite.
    limits
        Kinematic limits.
    v_start, v_end
        Speed at the first and last sample (m/s), lowered to what is feasible there.

    Returns
    -------
    SpeedProfile
        Speeds and times at the samples.

    Notes
    -----
    The discretisation is exact where the constraints are constant and the optimal
    acceleration switches at samples; a switch inside an interval of length ``ds`` at
    speed ``v`` costs about ``a ds^2 / (8 v^3)`` seconds.
    """
    s, tangents, curvature, normals = _as_samples(s, tangents, curvature, normals)
    squared, times = squared_speeds_and_times(s, tangents, curvature, normals, limits,
                                               v_start, v_end)
    return SpeedProfile._trusted(s.copy(), np.sqrt(squared), times)


def squared_speeds_and_times(s: np.ndarray, tangents: np.ndarray, curvature: np.ndarray,
                              normals: np.ndarray, limits: KinematicLimits,
                              v_start: float = 0.0,
                              v_end: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Run :func:`time_optimal_profile` on contiguous writable float arrays.

    Returns the squared speeds and the times at the samples, as fresh arrays.
    """
    start = _check_boundary_speed("v_start", v_start)
    end = _check_boundary_speed("v_end", v_end)
    squared, times, error = _solve_profile(
        s, tangents, curvature, normals, (limits.v_horizontal, limits.v_up, limits.v_down),
        _Thrust(limits.max_specific_thrust, limits.gravity, limits.max_down_acceleration),
        start * start, end * end)
    if error:
        raise ValueError(f"speed profile: {_PROFILE_ERRORS[error]}")
    return squared, times


def time_optimal_profile_convex(s: np.ndarray, tangents: np.ndarray, curvature: np.ndarray,
                                normals: np.ndarray, limits: KinematicLimits,
                                v_start: float = 0.0, v_end: float = 0.0,
                                solver: str = "CLARABEL") -> SpeedProfile:
    """Solve the discretised problem of :func:`time_optimal_profile` as a convex program.

    Reference implementation for tests on small paths (it is slow).  Variables are the
    squared speeds ``b_i >= 0`` (at most the squared speed limit) and the interval
    accelerations ``a_i`` with ``b_{i+1} - b_i = 2 a_i ds_i``.  With ``C_j(b)`` the
    accelerations feasible at sample ``j`` at squared speed ``b`` (the thrust ball, a
    second-order cone ``|a u + b kappa n + g z_hat| <= Tmax / m``, and the vertical
    bound), each interval needs

    - ``a_i <= c`` for some ``c`` in ``C_{i+1}(b_{i+1})`` and ``a_i >= c`` for some ``c``
      in ``C_i(b_i)`` (the implicit conditions);
    - ``b_{i+1} <= x + 2 ds_i c`` for some ``x`` in ``[0, b_i]`` and ``c`` in
      ``C_i(x)``, and ``b_i <= y - 2 ds_i c`` for some ``y`` in ``[0, b_{i+1}]`` and
      ``c`` in ``C_{i+1}(y)`` (the explicit conditions, in their monotone hull).

    The travel time ``sum 2 ds_i / (sqrt(b_i) + sqrt(b_{i+1}))`` is made a second-order
    cone program as in Verscheure et al. (2009): ``r_i^2 <= b_i`` and
    ``e_i (r_i + r_{i+1}) >= 1``, minimising ``sum 2 ds_i e_i``.

    Parameters
    ----------
    s, tangents, curvature, normals, limits, v_start, v_end
        As for :func:`time_optimal_profile`.
    solver
        A cvxpy conic solver name.

    Returns
    -------
    SpeedProfile
        Speeds and times at the samples.
    """
    import cvxpy as cp

    start = _check_boundary_speed("v_start", v_start)
    end = _check_boundary_speed("v_end", v_end)
    path = _path_constraints(s, tangents, curvature, normals, limits)
    n = path.speed_cap_sq.shape[0]
    if n < 2:
        return SpeedProfile(np.asarray(s, dtype=float), np.zeros(n), np.zeros(n))
    moving = np.flatnonzero(path.ds > 0.0)
    still = np.flatnonzero(path.ds <= 0.0)
    m = moving.size
    squared = cp.Variable(n, nonneg=True)
    accel = cp.Variable(m)
    root = cp.Variable(n)
    inverse = cp.Variable(m, nonneg=True)
    finite_cap = np.flatnonzero(np.isfinite(path.speed_cap_sq))
    constraints = [squared[0] <= start * start, squared[n - 1] <= end * end]
    if finite_cap.size:
        constraints.append(squared[finite_cap] <= path.speed_cap_sq[finite_cap])
    double_ds = 2.0 * path.ds[moving]
    constraints.append(squared[moving + 1] - squared[moving]
                       == cp.multiply(double_ds, accel))
    if still.size:
        constraints.append(squared[still + 1] == squared[still])
    centripetal = path.curvature[:, None] * path.normals

    def feasible(samples: np.ndarray, acceleration: cp.Expression,
                 speed_sq: cp.Expression) -> list:
        """Constraints saying ``acceleration`` is in ``C_j(speed_sq)`` for these samples."""
        thrust_per_mass = [cp.multiply(path.tangents[samples, axis], acceleration)
                           + cp.multiply(centripetal[samples, axis], speed_sq)
                           + (limits.gravity if axis == 2 else 0.0) for axis in range(3)]
        return [cp.SOC(np.full(samples.size, limits.max_specific_thrust),
                       cp.vstack(thrust_per_mass), axis=0),
                thrust_per_mass[2] >= limits.min_specific_thrust]

    ceiling, floor = cp.Variable(m), cp.Variable(m)
    constraints += [accel <= ceiling, accel >= floor]
    constraints += feasible(moving + 1, ceiling, squared[moving + 1])
    constraints += feasible(moving, floor, squared[moving])
    start_hull, start_accel = cp.Variable(m, nonneg=True), cp.Variable(m)
    constraints += [start_hull <= squared[moving],
                    squared[moving + 1] <= start_hull + cp.multiply(double_ds, start_accel)]
    constraints += feasible(moving, start_accel, start_hull)
    end_hull, end_accel = cp.Variable(m, nonneg=True), cp.Variable(m)
    constraints += [end_hull <= squared[moving + 1],
                    squared[moving] <= end_hull - cp.multiply(double_ds, end_accel)]
    constraints += feasible(moving + 1, end_accel, end_hull)
    # r_i^2 <= b_i  as  |(2 r_i, b_i - 1)| <= b_i + 1.
    constraints.append(cp.SOC(squared + 1.0, cp.vstack([2.0 * root, squared - 1.0]), axis=0))
    pair_sum = root[moving] + root[moving + 1]
    # e (r_i + r_{i+1}) >= 1  as  |(2, r_i + r_{i+1} - e)| <= r_i + r_{i+1} + e.
    constraints.append(cp.SOC(pair_sum + inverse, cp.vstack([np.full(m, 2.0),
                                                              pair_sum - inverse]), axis=0))
    problem = cp.Problem(cp.Minimize(double_ds @ inverse), constraints)
    problem.solve(solver=solver)
    if problem.status not in ("optimal", "optimal_inaccurate"):
        raise ValueError(f"speed profile: the convex program is {problem.status}")
    speed = np.sqrt(np.maximum(squared.value, 0.0))
    times = np.zeros(n)
    pair_speed = speed[:-1] + speed[1:]
    steps = np.divide(2.0 * path.ds, pair_speed, out=np.zeros(n - 1), where=path.ds > 0.0)
    times[1:] = np.cumsum(steps)
    return SpeedProfile(np.asarray(s, dtype=float), speed, times)
