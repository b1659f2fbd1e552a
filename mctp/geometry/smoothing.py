"""Round the corners of a polyline route with circular arcs and sample the result.

Each interior vertex of the route is replaced by a circular arc tangent to both adjacent
segments, in the plane of the two segments, so the path keeps a continuous tangent.  The
tangent length ``L`` (from the vertex to where the arc meets a segment) is at most half of
each adjacent segment, so consecutive arcs never overlap.  Every arc is checked with a
caller's collision test and its tangent length halved until it is clear; a corner that
stays blocked is kept sharp, and the path stops there (infinite curvature).

The samples are what :func:`mctp.geometry.kinematics.time_optimal_profile` needs: arcs
every ``arc_step_m``; straights at their two ends and then at spacings growing
geometrically from each end (from ``STRAIGHT_FIRST_STEP_M`` by ``STRAIGHT_STEP_GROWTH``
up to ``straight_max_step_m``), since the speed on a straight changes only near its ends.
A sharp corner is two samples at the same place and arc length, with the incoming and the
outgoing tangent.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numba import njit

STRAIGHT_FIRST_STEP_M = 0.1
"""Spacing of the two samples nearest each end of a straight (m)."""

STRAIGHT_STEP_GROWTH = 1.3
"""Ratio of consecutive sample spacings on a straight, going inwards from an end."""

MAX_ARC_ANGLE_STEP_RAD = 0.15
"""Largest turn of the tangent between consecutive arc samples (rad)."""

_SAME_POINT_M = 1e-6
_COLLINEAR_SINE = 1e-9
_U_TURN_MARGIN_RAD = 1e-6

ClearanceTest = Callable[[np.ndarray], bool]
"""Says whether the polyline through points (m, 3) is collision-free."""


@dataclass(frozen=True)
class SmoothPath:
    """A route with rounded corners, sampled for speed planning.

    Parameters
    ----------
    xyz
        Sample positions (m), shape (n, 3).
    s
        Arc length at the samples (m), non-decreasing, shape (n,); repeated at a sharp
        corner.
    tangents
        Unit tangents (n, 3).
    curvature
        Curvature (1/m), shape (n,): 0 on straights, ``1 / radius`` on arcs and at their
        ends, ``inf`` at a sharp corner (a stop).
    normals
        Unit normals towards the centre of the arc (n, 3); zero where not on an arc.
    length_m
        Total path length (m).
    route_xyz
        The route after dropping repeated and collinear points (k, 3).
    tangent_lengths_m
        Tangent length used at each route point (k,); 0 at the two ends and at sharp
        corners.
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

    @property
    def sharp_corner_count(self) -> int:
        """Number of interior route points kept as sharp corners."""
        return int(np.count_nonzero(self.tangent_lengths_m[1:-1] == 0.0))


@njit(cache=True)
def _clean_route(route: np.ndarray) -> np.ndarray:
    """Drop repeated points, then interior points on a straight continuation."""
    k = route.shape[0]
    distinct = np.empty((k, 3))
    count = 0
    for i in range(k):
        if count > 0:
            dx = route[i, 0] - distinct[count - 1, 0]
            dy = route[i, 1] - distinct[count - 1, 1]
            dz = route[i, 2] - distinct[count - 1, 2]
            if math.sqrt(dx * dx + dy * dy + dz * dz) <= _SAME_POINT_M:
                continue
        distinct[count] = route[i]
        count += 1
    kept = np.empty((count, 3))
    kept_count = 0
    for i in range(count):
        if 0 < i < count - 1 and kept_count > 0:
            a = distinct[i] - kept[kept_count - 1]
            b = distinct[i + 1] - distinct[i]
            cross_x = a[1] * b[2] - a[2] * b[1]
            cross_y = a[2] * b[0] - a[0] * b[2]
            cross_z = a[0] * b[1] - a[1] * b[0]
            cross = math.sqrt(cross_x * cross_x + cross_y * cross_y + cross_z * cross_z)
            norms = math.sqrt(np.dot(a, a) * np.dot(b, b))
            if cross <= _COLLINEAR_SINE * norms and np.dot(a, b) > 0.0:
                continue
        kept[kept_count] = distinct[i]
        kept_count += 1
    return kept[:kept_count].copy()


@njit(cache=True)
def _inward_offsets(length: float, first_step: float, growth: float,
                    max_step: float) -> np.ndarray:
    """Distances from one end of a straight of this length, below half of it."""
    offsets = np.empty(64)
    count = 0
    distance = 0.0
    step = first_step
    while True:
        distance += step
        if distance >= 0.5 * length:
            break
        if count == offsets.shape[0]:
            offsets = np.concatenate((offsets, np.empty(offsets.shape[0])))
        offsets[count] = distance
        count += 1
        step = min(step * growth, max_step)
    return offsets[:count]


@njit(cache=True)
def _assemble_path(points: np.ndarray, tangent_request: np.ndarray, arc_step: float,
                   first_step: float, growth: float, max_step: float) -> tuple:
    """Sample the route with an arc of the requested tangent length at each corner.

    Returns ``xyz, s, tangents, curvature, normals, tangent_lengths, arc_first,
    arc_last``; ``arc_first[c]`` and ``arc_last[c]`` are the indices of the samples where
    the arc at route point ``c`` meets its segments (-1 without an arc).
    """
    k = points.shape[0]
    segments = max(k - 1, 0)
    directions = np.zeros((segments, 3))
    lengths = np.zeros(segments)
    for j in range(segments):
        delta = points[j + 1] - points[j]
        lengths[j] = math.sqrt(np.dot(delta, delta))
        directions[j] = delta / lengths[j]
    tangent_lengths = np.zeros(k)
    turn = np.zeros(k)
    radius = np.zeros(k)
    inward = np.zeros((k, 3))  # unit normal at the start of the arc, towards its centre
    for c in range(1, k - 1):
        incoming = directions[c - 1]
        outgoing = directions[c]
        cosine = min(1.0, max(-1.0, np.dot(incoming, outgoing)))
        turn[c] = math.acos(cosine)
        if tangent_request[c] > 0.0 and turn[c] < math.pi - _U_TURN_MARGIN_RAD:
            tangent_lengths[c] = min(tangent_request[c], 0.5 * lengths[c - 1],
                                     0.5 * lengths[c])
            radius[c] = tangent_lengths[c] / math.tan(0.5 * turn[c])
            across = outgoing - cosine * incoming
            inward[c] = across / math.sqrt(np.dot(across, across))

    # Count the samples.
    n = 0 if k > 1 else 1
    arc_pieces = np.zeros(k, dtype=np.int64)
    for j in range(segments):
        straight = lengths[j] - tangent_lengths[j] - tangent_lengths[j + 1]
        if straight <= 1e-9 * max(1.0, lengths[j]):
            n += 1
        else:
            n += 2 + 2 * _inward_offsets(straight, first_step, growth, max_step).shape[0]
        c = j + 1
        if c < k - 1 and tangent_lengths[c] > 0.0:
            arc_length = radius[c] * turn[c]
            arc_pieces[c] = max(2, math.ceil(arc_length / arc_step),
                                math.ceil(turn[c] / MAX_ARC_ANGLE_STEP_RAD))
            n += arc_pieces[c] - 1

    xyz = np.zeros((n, 3))
    s = np.zeros(n)
    tangents = np.zeros((n, 3))
    curvature = np.zeros(n)
    normals = np.zeros((n, 3))
    arc_first = np.full(k, -1, dtype=np.int64)
    arc_last = np.full(k, -1, dtype=np.int64)
    if k == 1:
        xyz[0] = points[0]
        tangents[0, 0] = 1.0
        return xyz, s, tangents, curvature, normals, tangent_lengths, arc_first, arc_last

    index = 0
    s_now = 0.0
    for j in range(segments):
        direction = directions[j]
        start = points[j] + tangent_lengths[j] * direction
        straight = max(lengths[j] - tangent_lengths[j] - tangent_lengths[j + 1], 0.0)
        # Curvature and normal where the straight meets the corner before and after it.
        start_curvature = 0.0
        start_normal = np.zeros(3)
        if j > 0:
            if tangent_lengths[j] > 0.0:
                start_curvature = 1.0 / radius[j]
                start_normal = (math.cos(turn[j]) * inward[j]
                                - math.sin(turn[j]) * directions[j - 1])
            else:
                start_curvature = math.inf
        end_curvature = 0.0
        end_normal = np.zeros(3)
        if j + 1 < k - 1:
            if tangent_lengths[j + 1] > 0.0:
                end_curvature = 1.0 / radius[j + 1]
                end_normal = inward[j + 1]
            else:
                end_curvature = math.inf
        if straight <= 1e-9 * max(1.0, lengths[j]):
            xyz[index] = start
            s[index] = s_now
            tangents[index] = direction
            if start_curvature >= end_curvature:
                curvature[index] = start_curvature
                normals[index] = start_normal
            else:
                curvature[index] = end_curvature
                normals[index] = end_normal
            if j > 0 and tangent_lengths[j] > 0.0:
                arc_last[j] = index
            index += 1
        else:
            offsets = _inward_offsets(straight, first_step, growth, max_step)
            m = offsets.shape[0]
            for q in range(2 * m + 2):
                if q == 0:
                    along = 0.0
                elif q <= m:
                    along = offsets[q - 1]
                elif q <= 2 * m:
                    along = straight - offsets[2 * m - q]
                else:
                    along = straight
                xyz[index + q] = start + along * direction
                s[index + q] = s_now + along
                tangents[index + q] = direction
            curvature[index] = start_curvature
            normals[index] = start_normal
            curvature[index + 2 * m + 1] = end_curvature
            normals[index + 2 * m + 1] = end_normal
            if j > 0 and tangent_lengths[j] > 0.0:
                arc_last[j] = index
            index += 2 * m + 2
        s_now += straight
        c = j + 1
        if c < k - 1 and tangent_lengths[c] > 0.0:
            arc_first[c] = index - 1
            incoming = directions[j]
            corner_start = points[c] - tangent_lengths[c] * incoming
            centre = corner_start + radius[c] * inward[c]
            pieces = arc_pieces[c]
            for q in range(1, pieces):
                angle = turn[c] * q / pieces
                cosine = math.cos(angle)
                sine = math.sin(angle)
                xyz[index] = centre - radius[c] * (cosine * inward[c] - sine * incoming)
                s[index] = s_now + radius[c] * angle
                tangents[index] = sine * inward[c] + cosine * incoming
                curvature[index] = 1.0 / radius[c]
                normals[index] = cosine * inward[c] - sine * incoming
                index += 1
            s_now += radius[c] * turn[c]
    return xyz, s, tangents, curvature, normals, tangent_lengths, arc_first, arc_last


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"smooth corners: {name} must be a positive number, got {value!r}")
    return value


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
        Arc length between arc samples (m); the tangent also turns by at most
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
    route = np.ascontiguousarray(route_xyz, dtype=float)
    if route.ndim != 2 or route.shape[0] < 1 or route.shape[1] != 3:
        raise ValueError(f"smooth corners: route_xyz must have shape (k, 3) with k >= 1, "
                         f"got {route.shape}")
    if not np.all(np.isfinite(route)):
        raise ValueError("smooth corners: route_xyz must be finite")
    max_tangent = _positive("max_tangent_m", max_tangent_m)
    arc_step = _positive("arc_step_m", arc_step_m)
    max_step = _positive("straight_max_step_m", straight_max_step_m)
    points = _clean_route(route)
    k = points.shape[0]
    request = np.full(k, max_tangent)
    request[0] = request[-1] = 0.0
    unchecked = list(range(1, k - 1)) if is_clear is not None else []
    halvings = 0
    while True:
        (xyz, s, tangents, curvature, normals, tangent_lengths, arc_first,
         arc_last) = _assemble_path(points, request, arc_step, STRAIGHT_FIRST_STEP_M,
                                    STRAIGHT_STEP_GROWTH, max_step)
        blocked = []
        for corner in unchecked:
            if tangent_lengths[corner] <= 0.0:
                continue
            arc_xyz = xyz[arc_first[corner]:arc_last[corner] + 1].copy()
            if not is_clear(arc_xyz):
                blocked.append(corner)
        if not blocked:
            break
        halvings += 1
        for corner in blocked:
            request[corner] = (0.5 * tangent_lengths[corner] if halvings <= max_halvings
                               else 0.0)
        unchecked = blocked
    length = float(s[-1])
    return SmoothPath(xyz, s, tangents, curvature, normals, length, points, tangent_lengths)
