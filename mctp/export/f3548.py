"""ASTM F3548-21 operational intents: one per drone, its timeline as 4D volumes.

Each drone's flight (its legs and its hovers at tasks; not the time it sits on a station's
pad before take-off, during a battery swap or after landing) is covered by Volume4Ds in
the standard's JSON shape::

    {"volume": {"outline_polygon": {"vertices": [{"lat": ..., "lng": ...}, ...]},
                "altitude_lower": {"value": ..., "reference": "W84", "units": "M"},
                "altitude_upper": {"value": ..., "reference": "W84", "units": "M"}},
     "time_start": {"value": "2026-12-16T09:00:00.000000Z", "format": "RFC3339"},
     "time_end": {"value": ..., "format": "RFC3339"}}

(the JSON that the ``uas_standards`` F3548 data model parses; plain dicts are written
because building its objects for every vertex is much slower). A volume covers the stretch
of trajectory flown in its time window: the outline is that stretch's ground track buffered
by ``a = separation / 2 - 0.5 m``; the altitude bounds are its height range padded by
``b`` (``vertical_separation / 2 - 0.5 m`` for the cylinder rule; for the sphere rule
``b = sqrt((s - 0.5)^2 - (s - 1)^2) / 2``, so that two volumes overlap in both only where
the drones come within ``s - 0.5 m`` in 3D); the time window is widened by the scenario's
time buffer where it has one (``[conflicts] time_buffer_s``). Volumes start as one per
leg and hover and are halved in time wherever one would intersect another drone's
volume, down to a minimum duration; a deconflicted plan's volumes then do not intersect.
Altitudes are WGS 84 heights: height above ground plus the georeference's ``ground_m``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import shapely

from mctp.errors import InputError
from mctp.export.geoplan import GeoPlan, rfc3339

#: Shortest volume (s) the splitting makes.
DEFAULT_MIN_VOLUME_S = 0.01

#: Tolerance (m) of the simplified ground track before it is buffered.
TRACK_TOLERANCE_M = 0.05

INTENTS_FORMAT = "mctp.f3548-intents/1"

#: Segments per quarter circle of the buffered outlines (inscribed: at most
#: ``a * (1 - cos(pi / 16))``, 0.18 m for a 9.5 m buffer, inside the true buffer).
QUAD_SEGS = 4


def volume_buffers(plan: GeoPlan) -> tuple[float, float]:
    """Horizontal and vertical half-extents ``(a, b)`` (m) around a stretch."""
    s = plan.separation_m
    a = max(s / 2 - 0.5, 0.01)
    if plan.shape == "cylinder":
        return a, max(plan.vertical_separation_m / 2 - 0.5, 0.01)
    return a, max(math.sqrt(max((s - 0.5) ** 2 - (s - 1) ** 2, 0.0)) / 2, 0.01)


@dataclass
class Volumes:
    """Volumes in local metres: drone index, time window, outline, altitude bounds."""

    uav: np.ndarray
    t0: np.ndarray
    t1: np.ndarray
    outline: np.ndarray
    z0: np.ndarray
    z1: np.ndarray

    def __len__(self) -> int:
        return len(self.uav)


@dataclass(frozen=True)
class Flights:
    """Every drone's sampled timeline, concatenated: times ``t``, positions ``xyz``;
    drone ``u`` holds rows ``start[u]:start[u + 1]``."""

    t: np.ndarray
    xyz: np.ndarray
    start: np.ndarray

    @classmethod
    def of(cls, plan: GeoPlan) -> Flights:
        """The plan's tracks, concatenated."""
        sizes = [len(track.t_s) for track in plan.tracks]
        return cls(np.concatenate([np.asarray(tr.t_s, float) for tr in plan.tracks] +
                                  [np.empty(0)]),
                   np.vstack([np.asarray(tr.xyz, float).reshape(-1, 3)
                              for tr in plan.tracks] + [np.empty((0, 3))]),
                   np.concatenate([[0], np.cumsum(sizes)]).astype(int))

    def track(self, u: int) -> tuple[np.ndarray, np.ndarray]:
        """Times and positions of drone ``u``."""
        s, e = self.start[u], self.start[u + 1]
        return self.t[s:e], self.xyz[s:e]

    def inner(self, uav: np.ndarray, t0: np.ndarray, t1: np.ndarray,
              ) -> tuple[np.ndarray, np.ndarray]:
        """Global row ranges ``[lo, hi)`` of drone ``uav[k]``'s samples strictly after
        ``t0[k]`` and strictly before ``t1[k]``."""
        order, cuts = grouped(uav)
        t0s, t1s = t0[order], t1[order]
        lo, hi = np.empty(len(uav), dtype=int), np.empty(len(uav), dtype=int)
        for s, e in zip(cuts[:-1], cuts[1:], strict=True):
            u = int(uav[order[s]])
            t, _ = self.track(u)
            lo[s:e] = np.searchsorted(t, t0s[s:e], "right") + self.start[u]
            hi[s:e] = np.searchsorted(t, t1s[s:e], "left") + self.start[u]
        out_lo, out_hi = np.empty_like(lo), np.empty_like(hi)
        out_lo[order], out_hi[order] = lo, hi
        return out_lo, out_hi

    def at(self, uav: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Positions of drone ``uav[k]`` at ``times[k]`` (linear interpolation)."""
        order, cuts = grouped(uav)
        ts = times[order]
        res = np.empty((3, len(uav)))
        for s, e in zip(cuts[:-1], cuts[1:], strict=True):
            t, xyz = self.track(int(uav[order[s]]))
            for c in range(3):
                res[c, s:e] = np.interp(ts[s:e], t, xyz[:, c])
        out = np.empty((len(uav), 3))
        out[order] = res.T
        return out


def grouped(values: np.ndarray) -> tuple[np.ndarray, list[int]]:
    """A stable order that groups equal values, and the group boundaries in it."""
    order = np.argsort(values, kind="stable")
    if len(values) == 0:
        return order, [0]
    cuts = np.flatnonzero(np.diff(values[order])) + 1
    return order, [0, *cuts.tolist(), len(values)]


def ranges(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The concatenated ``arange(lo[k], hi[k])`` and the ``k`` of each element."""
    counts = np.maximum(hi - lo, 0)
    owner = np.repeat(np.arange(len(lo)), counts)
    firsts = np.cumsum(counts) - counts
    return np.repeat(lo - firsts, counts) + np.arange(int(counts.sum())), owner


def flight_windows(plan: GeoPlan) -> list[tuple[int, float, float]]:
    """``(drone index, start, end)`` of every leg and task hover (the drone in the air)."""
    out = []
    for u, track in enumerate(plan.tracks):
        visits = track.visits
        for prev, visit in zip(visits[:-1], visits[1:], strict=True):
            out.append((u, float(prev.depart_s), float(visit.arrive_s)))
            if visit.kind == "task" and visit.depart_s is not None:
                out.append((u, float(visit.arrive_s), float(visit.depart_s)))
    return [w for w in out if w[2] > w[1]]


def make_volumes(flights: Flights, uav: np.ndarray, t0: np.ndarray, t1: np.ndarray,
                 a: float, b: float) -> Volumes:
    """The volumes of the windows ``(uav[k], t0[k], t1[k])`` (stretches cut in bulk,
    outlines buffered in one vectorised call)."""
    uav = np.asarray(uav, dtype=int)
    t0, t1 = np.asarray(t0, dtype=float), np.asarray(t1, dtype=float)
    n = len(uav)
    if n == 0:
        return Volumes(uav, t0, t1, np.empty(0, dtype=object), np.empty(0), np.empty(0))
    lo, hi = flights.inner(uav, t0, t1)
    sizes = hi - lo + 2
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    flat = np.empty((int(sizes.sum()), 3))
    ends = flights.at(np.concatenate([uav, uav]), np.concatenate([t0, t1]))
    flat[starts], flat[starts + sizes - 1] = ends[:n], ends[n:]
    rows, owner = ranges(lo, hi)
    flat[rows - lo[owner] + starts[owner] + 1] = flights.xyz[rows]
    z0 = np.minimum.reduceat(flat[:, 2], starts) - b
    z1 = np.maximum.reduceat(flat[:, 2], starts) + b
    lines = shapely.linestrings(flat[:, :2], indices=np.repeat(np.arange(n), sizes))
    track = lines.copy()
    bent = ~straight(flat[:, :2], starts, sizes)
    track[~bent] = shapely.linestrings(
        np.stack([flat[starts[~bent], :2], flat[(starts + sizes - 1)[~bent], :2]], axis=1))
    track[bent] = shapely.simplify(lines[bent], TRACK_TOLERANCE_M)
    outline = shapely.buffer(track, a, quad_segs=QUAD_SEGS)
    flat_track = shapely.is_empty(outline) | (shapely.length(lines) < 1e-6)
    if flat_track.any():  # a hover: the stretch is one point
        pts = shapely.points(flat[starts[flat_track], :2])
        outline[flat_track] = shapely.buffer(pts, a, quad_segs=QUAD_SEGS)
    shapely.prepare(outline)  # for the exact intersection tests
    return Volumes(uav, t0, t1, outline, z0, z1)


def time_boxes(t0, t1, z0, z1) -> np.ndarray:
    """The ``[t0, t1] x [z0, z1]`` boxes (padded by a millionth) that
    :func:`intersecting_pairs` indexes."""
    t0, t1, z0, z1 = (np.asarray(v, dtype=float) for v in (t0, t1, z0, z1))
    return shapely.box(t0 - 1e-6 * (1 + np.abs(t0)), z0 - 1e-6 * (1 + np.abs(z0)),
                       t1 + 1e-6 * (1 + np.abs(t1)), z1 + 1e-6 * (1 + np.abs(z1)))


def straight(xy: np.ndarray, starts: np.ndarray, sizes: np.ndarray) -> np.ndarray:
    """For each polyline ``xy[starts[k]:starts[k] + sizes[k]]``: True when its
    simplification (:data:`TRACK_TOLERANCE_M`) is surely its end points alone, that is,
    every point lies within half the tolerance of the segment from its first to its last
    point, and that segment is longer than the tolerance (no closed line). Two-point lines
    are straight. Such lines need no call to the simplifier (most legs, sampled along a
    straight path)."""
    n = len(starts)
    owner = np.repeat(np.arange(n), sizes)
    p0, p1 = xy[starts], xy[starts + sizes - 1]
    d = p1 - p0
    length2 = (d * d).sum(axis=1)
    rel = xy - p0[owner]
    s = np.clip((rel * d[owner]).sum(axis=1) / np.where(length2 > 0, length2, 1.0)[owner],
                0.0, 1.0)
    off = rel - s[:, None] * d[owner]
    far = np.maximum.reduceat((off * off).sum(axis=1), starts) if n else np.empty(0)
    tol = TRACK_TOLERANCE_M
    return (sizes == 2) | ((far < (tol / 2) ** 2) & (length2 > tol * tol))


def intersecting_pairs(uav, t0, t1, outline, z0, z1, query=None, boxes=None) -> np.ndarray:
    """Pairs ``(i, j)``, ``i < j``, of volumes of different drones that meet in 4D.

    Time windows and altitude ranges must overlap for a positive length (touching ends
    do not count); outlines must intersect. With ``query`` (volume indices), only the
    pairs holding one of those volumes. The time and altitude boxes first (an STRtree of
    ``[t0, t1] x [z0, z1]``, the most selective test: the drones fly at once over much of
    the same ground), then the exact time and altitude tests, the outlines' bounding
    boxes, and the exact outline test on what is left. ``boxes``: :func:`time_boxes` of
    the volumes, when the caller keeps them.
    """
    n = len(uav)
    if n < 2:
        return np.empty((0, 2), dtype=int)
    uav = np.asarray(uav)
    t0, t1, z0, z1 = (np.asarray(v, dtype=float) for v in (t0, t1, z0, z1))
    boxes = time_boxes(t0, t1, z0, z1) if boxes is None else boxes
    query = np.arange(n) if query is None else np.asarray(query, dtype=int)
    q, j = shapely.STRtree(boxes).query(boxes[query])
    i = query[q]
    keep = (uav[i] != uav[j]) & (t0[i] < t1[j]) & (t0[j] < t1[i]) & (z0[i] < z1[j]) & \
        (z0[j] < z1[i])
    i, j = i[keep], j[keep]
    bounds = shapely.bounds(outline)
    keep = (bounds[i, 0] <= bounds[j, 2]) & (bounds[j, 0] <= bounds[i, 2]) & \
        (bounds[i, 1] <= bounds[j, 3]) & (bounds[j, 1] <= bounds[i, 3])
    i, j = i[keep], j[keep]
    code = np.unique(np.minimum(i, j).astype(np.int64) * n + np.maximum(i, j))
    pairs = np.column_stack([code // n, code % n]).astype(int)
    if len(pairs):
        pairs = pairs[shapely.intersects(outline[pairs[:, 0]], outline[pairs[:, 1]])]
    return pairs.reshape(-1, 2).astype(int)


def meet_at_once(flights: Flights, u: np.ndarray, w: np.ndarray, t0: np.ndarray,
                 t1: np.ndarray, a: float, b: float) -> np.ndarray:
    """For each ``k``: True when drones ``u[k]`` and ``w[k]`` are, at one instant of
    ``[t0[k], t1[k]]``, within ``2a`` horizontally and ``2b`` vertically: their volumes
    then meet however fine they are cut (a conflict of the plan, not of the volumes).

    The instants looked at are the window's ends and both drones' samples inside it
    (the tracks are linear between samples)."""
    u, w = np.asarray(u, dtype=int), np.asarray(w, dtype=int)
    t0, t1 = np.asarray(t0, dtype=float), np.asarray(t1, dtype=float)
    n = len(u)
    times, pair = [t0, t1], [np.arange(n), np.arange(n)]
    for side in (u, w):
        rows, owner = ranges(*flights.inner(side, t0, t1))
        times.append(flights.t[rows])
        pair.append(owner)
    times, pair = np.concatenate(times), np.concatenate(pair)
    m = len(times)
    both = flights.at(np.concatenate([u[pair], w[pair]]), np.concatenate([times, times]))
    d = both[:m] - both[m:]
    close = (d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] < 4 * a * a) & (np.abs(d[:, 2]) < 2 * b)
    return (np.bincount(pair[close], minlength=n) > 0) & (t1 > t0)


def split_volumes(plan: GeoPlan, min_duration_s: float = DEFAULT_MIN_VOLUME_S,
                  ) -> tuple[Volumes, int]:
    """The plan's volumes, split until none meets another drone's or all are minimal.

    A pair whose drones come within the volumes' extents at one instant (a conflict of
    the plan itself) is not split: no cut could part it.

    Returns
    -------
    tuple of (Volumes, int)
        The volumes and how many pairs still intersect.
    """
    if not min_duration_s > 0:
        raise InputError(f"--min-volume-s: must be > 0, got {min_duration_s}")
    a, b = volume_buffers(plan)
    tb = plan.time_buffer_s
    flights = Flights.of(plan)
    w = np.array(flight_windows(plan), dtype=float).reshape(-1, 3)
    vols = make_volumes(flights, w[:, 0].astype(int), w[:, 1], w[:, 2], a, b)
    boxes = time_boxes(vols.t0 - tb, vols.t1 + tb, vols.z0, vols.z1)
    pairs = intersecting_pairs(vols.uav, vols.t0 - tb, vols.t1 + tb, vols.outline, vols.z0,
                               vols.z1, boxes=boxes)
    meets = meeting(flights, vols, pairs, a, b, min_duration_s)
    while True:
        hit = np.unique(pairs[~meets].ravel())
        hit = hit[(vols.t1[hit] - vols.t0[hit]) >= 2 * min_duration_s]
        if len(hit) == 0:
            return vols, len(pairs)
        keep = np.ones(len(vols), dtype=bool)
        keep[hit] = False
        stay = keep[pairs].all(axis=1)
        index = np.cumsum(keep) - 1
        pairs, meets = index[pairs[stay]], meets[stay]
        mid = (vols.t0[hit] + vols.t1[hit]) / 2
        new = make_volumes(flights, np.concatenate([vols.uav[hit], vols.uav[hit]]),
                           np.concatenate([vols.t0[hit], mid]),
                           np.concatenate([mid, vols.t1[hit]]), a, b)
        n_kept = int(keep.sum())
        vols = Volumes(*(np.concatenate([getattr(vols, f)[keep], getattr(new, f)])
                         for f in ("uav", "t0", "t1", "outline", "z0", "z1")))
        boxes = np.concatenate([boxes[keep], time_boxes(new.t0 - tb, new.t1 + tb, new.z0,
                                                        new.z1)])
        fresh = intersecting_pairs(vols.uav, vols.t0 - tb, vols.t1 + tb, vols.outline,
                                   vols.z0, vols.z1, query=np.arange(n_kept, len(vols)),
                                   boxes=boxes)
        pairs = np.vstack([pairs, fresh])
        meets = np.concatenate([meets, meeting(flights, vols, fresh, a, b, min_duration_s)])


def meeting(flights: Flights, vols: Volumes, pairs: np.ndarray, a: float, b: float,
            min_duration_s: float) -> np.ndarray:
    """:func:`meet_at_once` for each pair of volumes, over their common time (True
    without a look for a pair that no split could touch: both volumes are minimal)."""
    out = np.ones(len(pairs), dtype=bool)
    if len(pairs) == 0:
        return out
    splittable = (vols.t1 - vols.t0) >= 2 * min_duration_s
    i, j = pairs[:, 0], pairs[:, 1]
    look = splittable[i] | splittable[j]
    i, j = i[look], j[look]
    out[look] = meet_at_once(flights, vols.uav[i], vols.uav[j],
                             np.maximum(vols.t0[i], vols.t0[j]),
                             np.minimum(vols.t1[i], vols.t1[j]), a, b)
    return out


def rounded(values: np.ndarray, digits: int) -> list[float]:
    """``[round(v, digits) for v in values]``, in bulk: :func:`numpy.round` (scaled
    rounding) except near a half, where Python's correctly rounded ``round`` decides."""
    values = np.asarray(values, dtype=float)
    out = np.round(values, digits)
    scaled = values * 10.0 ** digits
    near = np.flatnonzero(np.abs(scaled - np.floor(scaled) - 0.5) < 1e-3)
    out = out.tolist()
    for k in near.tolist():
        out[k] = round(float(values[k]), digits)
    return out


def plan_intents(plan: GeoPlan, min_duration_s: float = DEFAULT_MIN_VOLUME_S) -> dict:
    """The plan's operational intents document (see the module docstring)."""
    vols, left = split_volumes(plan, min_duration_s)
    tb = plan.time_buffer_s
    ground = plan.georef.ground_m
    starts = rfc3339(plan.start, vols.t0 - tb)
    ends = rfc3339(plan.start, vols.t1 + tb)
    order = np.lexsort((vols.t0, vols.uav))
    coords, ring = shapely.get_coordinates(shapely.get_exterior_ring(vols.outline[order]),
                                           return_index=True)
    closing = np.ones(len(ring), dtype=bool)  # each ring's repeated first vertex
    closing[:-1] = ring[1:] != ring[:-1]
    coords, ring = coords[~closing], ring[~closing]
    lon, lat, _ = plan.georef.to_lonlat(coords[:, 0], coords[:, 1])
    lat, lon = rounded(lat, 9), rounded(lon, 9)
    vertices = [{"lat": la, "lng": lo} for la, lo in zip(lat, lon, strict=True)]
    cuts = np.concatenate([[0], np.cumsum(np.bincount(ring, minlength=len(order)))]).tolist()
    lower, upper = rounded(vols.z0[order] + ground, 3), rounded(vols.z1[order] + ground, 3)
    per_uav: list[list] = [[] for _ in plan.tracks]
    for n, k in enumerate(order.tolist()):
        volume = {"volume": {"outline_polygon": {"vertices": vertices[cuts[n]:cuts[n + 1]]},
                             "altitude_lower": {"value": lower[n], "reference": "W84",
                                                "units": "M"},
                             "altitude_upper": {"value": upper[n], "reference": "W84",
                                                "units": "M"}},
                  "time_start": {"value": starts[k], "format": "RFC3339"},
                  "time_end": {"value": ends[k], "format": "RFC3339"}}
        per_uav[vols.uav[k]].append(volume)
    a, b = volume_buffers(plan)
    return {"format": INTENTS_FORMAT, "scenario": plan.name,
            "start": rfc3339(plan.start, [0.0])[0],
            "separation_m": plan.separation_m, "horizontal_buffer_m": round(a, 4),
            "vertical_buffer_m": round(b, 4), "time_buffer_s": tb,
            "min_volume_s": min_duration_s, "intersecting_after_split": int(left),
            "operational_intents": [{"uav": t.id, "volumes": per_uav[u]}
                                    for u, t in enumerate(plan.tracks)]}


def write_f3548(plan: GeoPlan, path: Path,
                min_duration_s: float = DEFAULT_MIN_VOLUME_S) -> list[Path]:
    """Write the operational intents JSON; return the paths written."""
    path.write_text(json.dumps(plan_intents(plan, min_duration_s), check_circular=False),
                    encoding="utf-8")
    return [path]
