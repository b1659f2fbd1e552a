"""Round the corners of a polyline route with circular arcs and sample the result.

Each interior vertex of the route is replaced by a circular arc tangent to both adjacent
segments, in the plane of the two segments, so the path keeps a continuous tangent.  The
tangent length ``L`` (from the vertex to where the arc meets a segment) is at most half of
each adjacent segment, so consecutive arcs never overlap.  Every arc is checked with a
caller's collision test and its tangent length halved until it is clear; a corner that
stays blocked is kept sharp, and the path stops there (infinite curvature).

The samples are what :func:`mctp.geometry.flight.kinematics.time_optimal_profile` needs.  Each
straight and each arc is sampled at its two ends and then at spacings growing
geometrically inwards from each end (from ``STRAIGHT_FIRST_STEP_M`` by
``STRAIGHT_STEP_GROWTH``), up to ``straight_max_step_m`` on straights and up to
``arc_step_m`` on arcs, where the tangent also turns by at most
``MAX_ARC_ANGLE_STEP_RAD`` between samples.  The speed on a straight changes only near its
ends, and near the ends of pieces the acceleration changes fastest.
Where a straight meets an arc there are two samples at the same place and arc length, the
straight's (zero curvature) and the arc's, so that the curvature jumps between them; a
sharp corner is likewise two samples, with the incoming and the outgoing tangent and
infinite curvature.
"""

from __future__ import annotations

import math
from collections import namedtuple
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

from mctp.geometry.prism_clearance import grid_ranges_clear

STRAIGHT_FIRST_STEP_M = 0.1
"""Spacing of the two samples nearest each end of a straight (m)."""

STRAIGHT_STEP_GROWTH = 1.3
"""Ratio of consecutive sample spacings on a straight, going inwards from an end."""

MAX_ARC_ANGLE_STEP_RAD = 0.05
"""Largest turn of the tangent between consecutive arc samples (rad)."""

_SAME_POINT_M = 1e-6
_COLLINEAR_SINE = 1e-6  # a turn below about a microradian is no corner
_U_TURN_MARGIN_RAD = 1e-3  # a near reversal is a sharp corner, not a tiny arc

ClearanceTest = Callable[[np.ndarray], bool]
"""Says whether the polyline through points (m, 3) is collision-free.

A test that also has a method ``ranges_clear(xyz, first, last) -> bool array`` (as
:class:`mctp.geometry.prism_clearance.PrismIndex`) gets every arc of a pass in one call:
arc ``r`` is the polyline ``xyz[first[r]:last[r] + 1]``; one with ``grid_args`` (a
:class:`~mctp.geometry.prism_clearance.PrismIndex`) has every pass run compiled."""


@dataclass(frozen=True, eq=False)
class SmoothPath:
    """A route with rounded corners, sampled for speed planning.

    Parameters
    ----------
    xyz
        Sample positions (m), shape (n, 3).
    s
        Arc length at the samples (m), non-decreasing, shape (n,); repeated where a
        straight meets an arc and at a sharp corner.
    tangents
        Unit tangents (n, 3).
    curvature
        Curvature (1/m), shape (n,): 0 on straights, ``1 / radius`` on arcs, ``inf`` at
        a sharp corner (a stop).
    normals
        Unit normals towards the centre of the arc (n, 3); zero where not on an arc.
    length_m
        Total path length (m).
    route_xyz
        The route after dropping repeated and collinear points (k, 3).
    tangent_lengths_m
        Tangent length used at each route point (k,); 0 at the two ends and at sharp
        corners.

    Notes
    -----
    The arrays are read-only; paths compare by identity.
    """

    xyz: np.ndarray
    s: np.ndarray
    tangents: np.ndarray
    curvature: np.ndarray
    normals: np.ndarray
    length_m: float
    route_xyz: np.ndarray
    tangent_lengths_m: np.ndarray

    def __post_init__(self) -> None:
        for name in ("xyz", "s", "tangents", "curvature", "normals", "route_xyz",
                     "tangent_lengths_m"):
            array = np.array(getattr(self, name), dtype=float)
            array.setflags(write=False)
            object.__setattr__(self, name, array)
        object.__setattr__(self, "length_m", float(self.length_m))
        n = self.s.shape[0]
        if (self.xyz.shape != (n, 3) or self.tangents.shape != (n, 3)
                or self.curvature.shape != (n,) or self.normals.shape != (n, 3)):
            raise ValueError("smooth path: xyz, s, tangents, curvature and normals must "
                             "describe the same samples")

    @classmethod
    def _trusted(cls, xyz: np.ndarray, s: np.ndarray, tangents: np.ndarray,
                 curvature: np.ndarray, normals: np.ndarray, length_m: float,
                 route_xyz: np.ndarray, tangent_lengths_m: np.ndarray) -> SmoothPath:
        """Wrap fresh arrays known to be consistent, without copies or checks."""
        path = object.__new__(cls)
        for name, value in (("xyz", xyz), ("s", s), ("tangents", tangents),
                            ("curvature", curvature), ("normals", normals),
                            ("route_xyz", route_xyz), ("tangent_lengths_m", tangent_lengths_m)):
            value.setflags(write=False)
            object.__setattr__(path, name, value)
        object.__setattr__(path, "length_m", length_m)
        return path

    @property
    def sharp_corner_count(self) -> int:
        """Number of interior route points kept as sharp corners."""
        return int(np.count_nonzero(self.tangent_lengths_m[1:-1] == 0.0))


@njit(cache=True, error_model="numpy")
def _clean_route(route: np.ndarray) -> np.ndarray:
    """Drop repeated points, then interior points on a straight continuation."""
    n = route.shape[0]
    distinct = np.empty((n, 3))
    count = 1
    distinct[0] = route[0]
    for i in range(1, n):
        dx = route[i, 0] - distinct[count - 1, 0]
        dy = route[i, 1] - distinct[count - 1, 1]
        dz = route[i, 2] - distinct[count - 1, 2]
        if math.sqrt(dx * dx + dy * dy + dz * dz) > _SAME_POINT_M:
            distinct[count] = route[i]
            count += 1
    kept = np.empty((count, 3))
    kept[0] = distinct[0]
    size = 1
    for i in range(1, count - 1):
        ax = distinct[i, 0] - kept[size - 1, 0]
        ay = distinct[i, 1] - kept[size - 1, 1]
        az = distinct[i, 2] - kept[size - 1, 2]
        bx = distinct[i + 1, 0] - distinct[i, 0]
        by = distinct[i + 1, 1] - distinct[i, 1]
        bz = distinct[i + 1, 2] - distinct[i, 2]
        cx, cy, cz = ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx
        cross = math.sqrt(cx * cx + cy * cy + cz * cz)
        norms = math.sqrt(ax * ax + ay * ay + az * az) * math.sqrt(bx * bx + by * by + bz * bz)
        if cross > _COLLINEAR_SINE * norms or ax * bx + ay * by + az * bz <= 0.0:
            kept[size] = distinct[i]
            size += 1
    if count > 1:
        kept[size] = distinct[count - 1]
        size += 1
    return kept[:size].copy()


@njit(cache=True, error_model="numpy")
def _spaced_count(length: float, first_step: float, growth: float, max_step: float) -> int:
    """Number of positions :func:`_spaced_positions` puts on a piece of this length."""
    inward = 0
    last = 0.0
    distance = first_step
    step = first_step
    while distance < 0.5 * length:
        inward += 1
        last = distance
        step = min(step * growth, max_step)
        distance += step
    return 2 + 2 * inward + (1 if length - 2.0 * last > max_step else 0)


@njit(cache=True, error_model="numpy")
def _spaced_positions(length: float, first_step: float, growth: float, max_step: float,
                      count: int) -> np.ndarray:
    """Positions along a piece: both ends, then spacings growing inwards from each end.

    The spacing starts at ``first_step`` and grows by ``growth`` up to ``max_step``; a
    middle position is added when the two innermost are more than ``max_step`` apart.
    """
    positions = np.empty(count)
    positions[0] = 0.0
    positions[count - 1] = length
    inward = (count - 2) // 2
    distance = first_step
    step = first_step
    for q in range(1, inward + 1):
        positions[q] = distance
        positions[count - 1 - q] = length - distance
        step = min(step * growth, max_step)
        distance += step
    if count % 2 == 1:
        positions[inward + 1] = 0.5 * length
    return positions


#: A route's segments and the arc at each of its points (:func:`_corner_arcs`).
_Corners = namedtuple("_Corners", ["directions", "lengths", "tangent_lengths", "turn",
                                   "radius", "inward"])

#: The samples of a path, filled by :func:`_sample_straight` and :func:`_sample_arc`.
_Samples = namedtuple("_Samples", ["xyz", "s", "tangents", "curvature", "normals"])

# The steps of _assemble_path are inlined into it (inline="always"): each is called once,
# and one compiled function compiles faster than five.


@njit(cache=True, error_model="numpy", inline="always")
def _corner_arcs(points: np.ndarray, tangent_request: np.ndarray) -> _Corners:
    """The route's segments, and at each corner the arc of the requested tangent length.

    ``directions`` (k - 1, 3) and ``lengths`` (k - 1,) are the segments' unit vectors and
    lengths; per route point, ``tangent_lengths`` is its arc's tangent length (0: no
    arc, at the ends, at a near reversal and where none is requested; else at most half
    of each adjacent segment), ``turn`` the turn of the route there, ``radius`` the arc's
    radius and ``inward`` the unit normal where the arc starts, towards its centre (set
    only where there is an arc).
    """
    k = points.shape[0]
    segments = max(k - 1, 0)
    directions = np.empty((segments, 3))
    lengths = np.empty(segments)
    for j in range(segments):
        dx = points[j + 1, 0] - points[j, 0]
        dy = points[j + 1, 1] - points[j, 1]
        dz = points[j + 1, 2] - points[j, 2]
        lengths[j] = math.sqrt(dx * dx + dy * dy + dz * dz)
        directions[j, 0] = dx / lengths[j]
        directions[j, 1] = dy / lengths[j]
        directions[j, 2] = dz / lengths[j]
    tangent_lengths = np.empty(k)
    turn = np.empty(k)
    radius = np.empty(k)
    inward = np.empty((k, 3))
    for c in range(k):
        tangent_lengths[c] = turn[c] = radius[c] = 0.0
    for c in range(1, k - 1):
        cosine = 0.0
        for axis in range(3):
            cosine += directions[c - 1, axis] * directions[c, axis]
        cosine = min(1.0, max(-1.0, cosine))
        turn[c] = math.acos(cosine)
        if tangent_request[c] > 0.0 and turn[c] < math.pi - _U_TURN_MARGIN_RAD:
            tangent_lengths[c] = min(tangent_request[c], 0.5 * lengths[c - 1],
                                     0.5 * lengths[c])
            radius[c] = tangent_lengths[c] / math.tan(0.5 * turn[c])
            across = 0.0
            for axis in range(3):
                inward[c, axis] = directions[c, axis] - cosine * directions[c - 1, axis]
                across += inward[c, axis] * inward[c, axis]
            across = math.sqrt(across)
            for axis in range(3):
                inward[c, axis] /= across
    return _Corners(directions, lengths, tangent_lengths, turn, radius, inward)


@njit(cache=True, error_model="numpy", inline="always")
def _sample_counts(corners: _Corners, arc_step: float, first_step: float, growth: float,
                   max_step: float) -> tuple:
    """How many samples each straight and each arc gets, and all of them.

    A straight has none when arcs meet on it, else both ends and positions spaced
    inwards from each (:func:`_spaced_count`); an arc likewise, its spacing capped by the
    largest turn of the tangent. Returns ``straights`` (the straights' lengths),
    ``straight_counts``, ``arc_counts`` (-1 without an arc), ``arc_max_step`` (the arcs'
    largest spacing) and the number of samples.
    """
    lengths, tangent_lengths = corners.lengths, corners.tangent_lengths
    radius, turn = corners.radius, corners.turn
    k = tangent_lengths.shape[0]
    segments = lengths.shape[0]
    n = 0 if k > 1 else 1
    straight_counts = np.empty(segments, dtype=np.int64)
    straights = np.empty(segments)
    arc_max_step = np.empty(k)
    arc_counts = np.full(k, -1, dtype=np.int64)
    for j in range(segments):
        straights[j] = max(lengths[j] - tangent_lengths[j] - tangent_lengths[j + 1], 0.0)
        straight_counts[j] = 0
        if straights[j] > 1e-9 * max(1.0, lengths[j]):
            straight_counts[j] = _spaced_count(straights[j], first_step, growth, max_step)
            n += straight_counts[j]
        c = j + 1
        if c < k - 1 and tangent_lengths[c] > 0.0:
            arc_max_step[c] = min(arc_step, radius[c] * MAX_ARC_ANGLE_STEP_RAD)
            arc_counts[c] = _spaced_count(radius[c] * turn[c], min(first_step,
                                                                   arc_max_step[c]),
                                          growth, arc_max_step[c])
            n += arc_counts[c]
    return straights, straight_counts, arc_counts, arc_max_step, n


@njit(cache=True, error_model="numpy", inline="always")
def _sample_straight(samples: _Samples, index: int, s_now: float, positions: np.ndarray,
                     points: np.ndarray, j: int, corners: _Corners) -> None:
    """Write the samples of segment ``j``'s straight at ``positions`` along it, from
    sample ``index`` on; ``s_now`` is the arc length where the straight starts."""
    xyz, s, tangents, curvature = samples.xyz, samples.s, samples.tangents, samples.curvature
    directions, tangent_lengths = corners.directions, corners.tangent_lengths
    k = points.shape[0]
    count = positions.shape[0]
    for q in range(count):
        s[index + q] = s_now + positions[q]
        for axis in range(3):
            xyz[index + q, axis] = (points[j, axis] + (tangent_lengths[j]
                                                       + positions[q])
                                    * directions[j, axis])
            tangents[index + q, axis] = directions[j, axis]
    if tangent_lengths[j + 1] == 0.0:  # ends on a route point: hit it exactly
        for axis in range(3):
            xyz[index + count - 1, axis] = points[j + 1, axis]
    # A sharp corner at either end is a stop.
    if j > 0 and tangent_lengths[j] == 0.0:
        curvature[index] = math.inf
    if j + 1 < k - 1 and tangent_lengths[j + 1] == 0.0:
        curvature[index + count - 1] = math.inf


@njit(cache=True, error_model="numpy", inline="always")
def _sample_arc(samples: _Samples, index: int, s_now: float, positions: np.ndarray,
                points: np.ndarray, c: int, corners: _Corners) -> None:
    """Write the samples of the arc at route point ``c`` at ``positions`` along it, from
    sample ``index`` on; ``s_now`` is the arc length where the arc starts."""
    incoming_direction = corners.directions[c - 1]
    tangent_length, inward = corners.tangent_lengths[c], corners.inward[c]
    radius, turn = corners.radius[c], corners.turn[c]
    arc_length = radius * turn
    for q in range(positions.shape[0]):
        # The last position is exactly arc_length, so s matches where the arc ends.
        angle = turn * (positions[q] / arc_length)
        cosine = math.cos(angle)
        sine = math.sin(angle)
        # The offset from the arc start along it and towards the centre, with
        # 1 - cos written as 2 sin^2(angle / 2) to stay exact on huge radii.
        along = radius * sine
        across = 2.0 * radius * math.sin(0.5 * angle) ** 2
        samples.s[index] = s_now + positions[q]
        samples.curvature[index] = 1.0 / radius
        for axis in range(3):
            incoming = incoming_direction[axis]
            corner_start = points[c, axis] - tangent_length * incoming
            samples.xyz[index, axis] = corner_start + along * incoming + across * inward[axis]
            samples.tangents[index, axis] = sine * inward[axis] + cosine * incoming
            samples.normals[index, axis] = cosine * inward[axis] - sine * incoming
        index += 1


@njit(cache=True, error_model="numpy")
def _assemble_path(points: np.ndarray, tangent_request: np.ndarray, arc_step: float,
                   first_step: float, growth: float, max_step: float) -> tuple:
    """Sample the route with an arc of the requested tangent length at each corner.

    Returns ``xyz, s, tangents, curvature, normals, tangent_lengths, arc_first,
    arc_last``; ``arc_first[c]`` and ``arc_last[c]`` are the indices of the samples where
    the arc at route point ``c`` meets its segments (-1 without an arc).
    """
    k = points.shape[0]
    corners = _corner_arcs(points, tangent_request)
    tangent_lengths = corners.tangent_lengths
    straights, straight_counts, arc_counts, arc_max_step, n = _sample_counts(
        corners, arc_step, first_step, growth, max_step)
    samples = _Samples(np.empty((n, 3)), np.empty(n), np.empty((n, 3)), np.zeros(n),
                       np.zeros((n, 3)))
    arc_first = np.full(k, -1, dtype=np.int64)
    arc_last = np.full(k, -1, dtype=np.int64)
    if k == 1:
        samples.s[0] = 0.0
        for axis in range(3):
            samples.xyz[0, axis] = points[0, axis]
            samples.tangents[0, axis] = 1.0 if axis == 0 else 0.0
    index = 0
    s_now = 0.0
    for j in range(k - 1):
        if straight_counts[j] > 0:
            positions = _spaced_positions(straights[j], first_step, growth, max_step,
                                          straight_counts[j])
            _sample_straight(samples, index, s_now, positions, points, j, corners)
            index += straight_counts[j]
            s_now += straights[j]
        c = j + 1
        if c < k - 1 and tangent_lengths[c] > 0.0:
            arc_first[c] = index
            arc_length = corners.radius[c] * corners.turn[c]
            positions = _spaced_positions(arc_length, min(first_step, arc_max_step[c]),
                                          growth, arc_max_step[c], arc_counts[c])
            _sample_arc(samples, index, s_now, positions, points, c, corners)
            index += arc_counts[c]
            arc_last[c] = index - 1
            s_now += arc_length
    return (samples.xyz, samples.s, samples.tangents, samples.curvature, samples.normals,
            tangent_lengths, arc_first, arc_last)


@njit(cache=True, error_model="numpy")
def _smooth_in_grid(points: np.ndarray, max_tangent: float, arc_step: float,
                    max_halvings: int, max_step: float, cells, prisms) -> tuple:
    """:func:`smooth_samples`'s passes, compiled, with the arcs tested by
    :func:`mctp.geometry.prism_clearance.grid_ranges_clear` (``cells`` and ``prisms``: a
    :class:`~mctp.geometry.prism_clearance.PrismIndex`'s ``grid_args``): the same passes,
    in one call. Returns ``xyz, s, tangents, curvature, normals, tangent_lengths``."""
    k = points.shape[0]
    request = np.full(k, max_tangent)
    request[0] = 0.0
    request[k - 1] = 0.0
    unchecked = np.zeros(k, dtype=np.bool_)
    for c in range(1, k - 1):
        unchecked[c] = True
    halvings = 0
    while True:
        (xyz, s, tangents, curvature, normals, tangent_lengths, arc_first,
         arc_last) = _assemble_path(points, request, arc_step, STRAIGHT_FIRST_STEP_M,
                                    STRAIGHT_STEP_GROWTH, max_step)
        count = 0
        for c in range(k):
            if unchecked[c] and tangent_lengths[c] > 0.0:
                count += 1
        corners = np.empty(count, dtype=np.int64)
        first = np.empty(count, dtype=np.int64)
        last = np.empty(count, dtype=np.int64)
        count = 0
        for c in range(k):
            if unchecked[c] and tangent_lengths[c] > 0.0:
                corners[count], first[count], last[count] = c, arc_first[c], arc_last[c]
                count += 1
            unchecked[c] = False
        blocked = False
        if count > 0:
            clear = grid_ranges_clear(xyz, first, last, cells, prisms)
            for r in range(count):
                if not clear[r]:
                    blocked = True
                    unchecked[corners[r]] = True
        if not blocked:
            return xyz, s, tangents, curvature, normals, tangent_lengths
        halvings += 1
        for c in range(k):
            if unchecked[c]:
                request[c] = 0.5 * tangent_lengths[c] if halvings <= max_halvings else 0.0


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"smooth corners: {name} must be a positive number, got {value!r}")
    return value


def smooth_samples(route_xyz: np.ndarray, is_clear: ClearanceTest | None,
                    max_tangent_m: float, arc_step_m: float, max_halvings: int,
                    straight_max_step_m: float) -> tuple[np.ndarray, ...]:
    """Do the work of :func:`smooth_corners`, returning fresh writable arrays.

    Returns ``xyz, s, tangents, curvature, normals, route_xyz, tangent_lengths_m``.
    """
    route = np.ascontiguousarray(route_xyz, dtype=float)
    if route.ndim != 2 or route.shape[0] < 1 or route.shape[1] != 3:
        raise ValueError(f"smooth corners: route_xyz must have shape (k, 3) with k >= 1, "
                         f"got {route.shape}")
    if not np.isfinite(route).all():
        raise ValueError("smooth corners: route_xyz must be finite")
    max_tangent = _positive("max_tangent_m", max_tangent_m)
    arc_step = _positive("arc_step_m", arc_step_m)
    max_step = _positive("straight_max_step_m", straight_max_step_m)
    if int(max_halvings) != max_halvings or max_halvings < 0:
        raise ValueError(f"smooth corners: max_halvings must be a non-negative integer, "
                         f"got {max_halvings!r}")
    points = _clean_route(route if route.flags.writeable else route.copy())
    grid_args = getattr(is_clear, "grid_args", None)
    if grid_args is not None:  # a PrismIndex: every pass in one compiled call
        xyz, s, tangents, curvature, normals, tangent_lengths = _smooth_in_grid(
            points, max_tangent, arc_step, int(max_halvings), max_step, *grid_args)
        return xyz, s, tangents, curvature, normals, points, tangent_lengths
    k = points.shape[0]
    request = np.full(k, max_tangent)
    request[[0, -1]] = 0.0
    unchecked = list(range(1, k - 1)) if is_clear is not None else []
    halvings = 0
    while True:
        (xyz, s, tangents, curvature, normals, tangent_lengths, arc_first,
         arc_last) = _assemble_path(points, request, arc_step, STRAIGHT_FIRST_STEP_M,
                                    STRAIGHT_STEP_GROWTH, max_step)
        arcs = [corner for corner in unchecked if tangent_lengths[corner] > 0.0]
        if arcs and hasattr(is_clear, "ranges_clear"):  # one compiled call for every arc
            corners = np.array(arcs)
            clear = is_clear.ranges_clear(xyz, arc_first[corners], arc_last[corners])
            blocked = [corner for corner, ok in zip(arcs, clear, strict=True) if not ok]
        else:
            blocked = [corner for corner in arcs
                       if not is_clear(xyz[arc_first[corner]:arc_last[corner] + 1].copy())]
        if not blocked:
            return xyz, s, tangents, curvature, normals, points, tangent_lengths
        halvings += 1
        for corner in blocked:
            request[corner] = (0.5 * tangent_lengths[corner] if halvings <= max_halvings
                               else 0.0)
        unchecked = blocked


def smooth_corners(route_xyz: np.ndarray, is_clear: ClearanceTest | None,
                   max_tangent_m: float = 20.0, arc_step_m: float = 1.0, *,
                   max_halvings: int = 3, straight_max_step_m: float = 20.0) -> SmoothPath:
    """Replace the corners of a route by tangent circular arcs and sample the path.

    Parameters
    ----------
    route_xyz
        Route polyline (k, 3) in metres, k >= 1; repeated points and interior points on
        a straight continuation are dropped.
    is_clear
        ``is_clear(points)`` says whether the polyline through ``points`` (m, 3) is
        collision-free; it is called with each arc's samples, from where the arc leaves
        the incoming segment to where it joins the outgoing one.  ``None`` accepts every
        arc.
    max_tangent_m
        Largest tangent length (m), the distance from a corner to where its arc starts;
        it is also at most half of each adjacent segment.
    arc_step_m
        Largest arc length between arc samples (m); the tangent also turns by at most
        ``MAX_ARC_ANGLE_STEP_RAD`` between samples.
    max_halvings
        How many times a blocked arc's tangent length is halved before the corner is kept
        sharp.
    straight_max_step_m
        Largest spacing of samples on a straight (m).

    Returns
    -------
    SmoothPath
        The sampled path.
    """
    xyz, s, tangents, curvature, normals, points, tangent_lengths = smooth_samples(
        route_xyz, is_clear, max_tangent_m, arc_step_m, max_halvings, straight_max_step_m)
    return SmoothPath._trusted(xyz, s, tangents, curvature, normals, float(s[-1]), points,
                               tangent_lengths)
