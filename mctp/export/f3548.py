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
because building its objects for every vertex is ten times slower). A volume covers the stretch of
trajectory flown in its time window: the outline is that stretch's ground track buffered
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


def make_volumes(plan: GeoPlan, windows, a: float, b: float) -> Volumes:
    """The volumes of the given windows (stretches cut per drone, outlines buffered in
    one vectorised call)."""
    w = np.array(windows, dtype=float).reshape(-1, 3)
    n = len(w)
    uav = w[:, 0].astype(int)
    parts: list = [None] * n
    for u in np.unique(uav):
        rows = np.flatnonzero(uav == u)
        track = plan.tracks[u]
        t, xyz = track.t_s, track.xyz
        t0, t1 = w[rows, 1], w[rows, 2]
        lo, hi = np.searchsorted(t, t0, "right"), np.searchsorted(t, t1, "left")
        first = np.column_stack([np.interp(t0, t, xyz[:, c]) for c in range(3)])
        last = np.column_stack([np.interp(t1, t, xyz[:, c]) for c in range(3)])
        for k, r in enumerate(rows):
            parts[r] = np.vstack([first[k:k + 1], xyz[lo[k]:hi[k]], last[k:k + 1]])
    sizes = np.array([len(p) for p in parts])
    flat = np.vstack(parts)
    starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
    z0 = np.minimum.reduceat(flat[:, 2], starts) - b
    z1 = np.maximum.reduceat(flat[:, 2], starts) + b
    lines = shapely.linestrings(flat[:, :2], indices=np.repeat(np.arange(n), sizes))
    outline = shapely.buffer(shapely.simplify(lines, TRACK_TOLERANCE_M), a,
                             quad_segs=QUAD_SEGS)
    flat_track = shapely.is_empty(outline) | (shapely.length(lines) < 1e-6)
    if flat_track.any():  # a hover: the stretch is one point
        pts = shapely.points(flat[starts[flat_track], :2])
        outline[flat_track] = shapely.buffer(pts, a, quad_segs=QUAD_SEGS)
    return Volumes(uav, w[:, 1], w[:, 2], outline, z0, z1)


def intersecting_pairs(uav, t0, t1, outline, z0, z1, query=None) -> np.ndarray:
    """Pairs ``(i, j)``, ``i < j``, of volumes of different drones that meet in 4D.

    Time windows and altitude ranges must overlap for a positive length (touching ends
    do not count); outlines must intersect. With ``query`` (volume indices), only the
    pairs holding one of those volumes. Boxes first (STRtree), then the cheap time and
    altitude tests, then the exact outline test on what is left.
    """
    if len(uav) < 2:
        return np.empty((0, 2), dtype=int)
    tree = shapely.STRtree(outline)
    query = np.arange(len(uav)) if query is None else np.asarray(query, dtype=int)
    q, j = tree.query(outline[query])
    i = query[q]
    keep = (i != j) & (uav[i] != uav[j])
    i, j = i[keep], j[keep]
    keep = (t0[i] < t1[j]) & (t0[j] < t1[i]) & (z0[i] < z1[j]) & (z0[j] < z1[i])
    i, j = np.minimum(i[keep], j[keep]), np.maximum(i[keep], j[keep])
    pairs = np.unique(np.column_stack([i, j]), axis=0) if len(i) else np.empty((0, 2), int)
    if len(pairs):
        pairs = pairs[shapely.intersects(outline[pairs[:, 0]], outline[pairs[:, 1]])]
    return pairs.reshape(-1, 2).astype(int)


def meet_at_once(plan: GeoPlan, u: int, w: int, t0: float, t1: float, a: float,
                 b: float) -> bool:
    """True when drones ``u`` and ``w`` are, at one instant of ``[t0, t1]``, within
    ``2a`` horizontally and ``2b`` vertically: their volumes then meet however fine they
    are cut (a conflict of the plan, not of the volumes)."""
    if t1 <= t0:
        return False
    ta, tw = plan.tracks[u].t_s, plan.tracks[w].t_s
    times = np.concatenate([[t0, t1], ta[np.searchsorted(ta, t0, "right"):
                                         np.searchsorted(ta, t1, "left")],
                            tw[np.searchsorted(tw, t0, "right"):np.searchsorted(tw, t1, "left")]])
    xa, xw = plan.tracks[u].xyz, plan.tracks[w].xyz
    dx = np.interp(times, ta, xa[:, 0]) - np.interp(times, tw, xw[:, 0])
    dy = np.interp(times, ta, xa[:, 1]) - np.interp(times, tw, xw[:, 1])
    dz = np.interp(times, ta, xa[:, 2]) - np.interp(times, tw, xw[:, 2])
    return bool(((dx * dx + dy * dy < 4 * a * a) & (np.abs(dz) < 2 * b)).any())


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
    windows = flight_windows(plan)
    vols = make_volumes(plan, windows, a, b)
    pairs = intersecting_pairs(vols.uav, vols.t0 - tb, vols.t1 + tb, vols.outline, vols.z0,
                               vols.z1)
    meets = meeting(plan, vols, pairs, a, b, min_duration_s)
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
        new_windows = [(int(u), float(s), float(m)) for u, s, m in
                       zip(vols.uav[hit], vols.t0[hit], mid, strict=True)]
        new_windows += [(int(u), float(m), float(e)) for u, m, e in
                        zip(vols.uav[hit], mid, vols.t1[hit], strict=True)]
        new = make_volumes(plan, new_windows, a, b)
        n_kept = int(keep.sum())
        vols = Volumes(*(np.concatenate([getattr(vols, f)[keep], getattr(new, f)])
                         for f in ("uav", "t0", "t1", "outline", "z0", "z1")))
        fresh = intersecting_pairs(vols.uav, vols.t0 - tb, vols.t1 + tb, vols.outline,
                                   vols.z0, vols.z1, query=np.arange(n_kept, len(vols)))
        pairs = np.vstack([pairs, fresh])
        meets = np.concatenate([meets, meeting(plan, vols, fresh, a, b, min_duration_s)])


def meeting(plan: GeoPlan, vols: Volumes, pairs: np.ndarray, a: float, b: float,
            min_duration_s: float) -> np.ndarray:
    """:func:`meet_at_once` for each pair of volumes, over their common time (True
    without a look for a pair that no split could touch: both volumes are minimal)."""
    splittable = (vols.t1 - vols.t0) >= 2 * min_duration_s
    return np.array([not (splittable[i] or splittable[j]) or
                     meet_at_once(plan, int(vols.uav[i]), int(vols.uav[j]),
                                  max(vols.t0[i], vols.t0[j]), min(vols.t1[i], vols.t1[j]),
                                  a, b) for i, j in pairs], dtype=bool)


def altitude(value: float) -> dict:
    """An F3548 Altitude: metres above the WGS 84 ellipsoid."""
    return {"value": round(float(value), 3), "reference": "W84", "units": "M"}


def plan_intents(plan: GeoPlan, min_duration_s: float = DEFAULT_MIN_VOLUME_S) -> dict:
    """The plan's operational intents document (see the module docstring)."""
    vols, left = split_volumes(plan, min_duration_s)
    tb = plan.time_buffer_s
    ground = plan.georef.ground_m
    starts = rfc3339(plan.start, vols.t0 - tb)
    ends = rfc3339(plan.start, vols.t1 + tb)
    rings = [shapely.get_coordinates(p.exterior)[:-1] for p in vols.outline]
    sizes = np.cumsum([0] + [len(r) for r in rings])
    flat = np.vstack(rings)
    lon, lat, _ = plan.georef.to_lonlat(flat[:, 0], flat[:, 1])
    per_uav: list[list] = [[] for _ in plan.tracks]
    order = np.lexsort((vols.t0, vols.uav))
    for k in order:
        s, e = sizes[k], sizes[k + 1]
        vertices = [{"lat": round(float(la), 9), "lng": round(float(lo), 9)}
                    for la, lo in zip(lat[s:e], lon[s:e], strict=True)]
        volume = {"volume": {"outline_polygon": {"vertices": vertices},
                             "altitude_lower": altitude(vols.z0[k] + ground),
                             "altitude_upper": altitude(vols.z1[k] + ground)},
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
    path.write_text(json.dumps(plan_intents(plan, min_duration_s)), encoding="utf-8")
    return [path]
