"""Every conflict of a timed plan, found exactly on the drones' piecewise-linear timelines.

Each drone comes with its whole timeline in absolute time (a
:class:`~mctp.geometry.flight.trajectory.Trajectory`, hovering included, positions linear between
samples) and the intervals that say what it does when: ``("leg", "s1->i38", t0, t1)``,
``("hover", "i38", t0, t1)`` or ``("station", "s1", t0, t1)``. Times outside every
interval are spent on the ground and take no part.

* Leg and hover intervals of two drones conflict when the drones are within the
  separation (``rules.shape``: sphere or cylinder, tangential contact included) at a
  time both intervals cover. Over the intervals' common time, the union of both
  trajectories' sample times cuts it into pieces on which both positions are linear, so
  the relative position is linear in time: the times within the separation and the
  closest approach on each piece are closed form. Consecutive conflicting pieces of the
  same pair of intervals make one conflict.
* Station intervals only take part in station occupancy (one drone on a station at a
  time, :func:`~mctp.geometry.conflicts.exact.station_occupancy_conflict`): two drones'
  station intervals at the same station conflict when they overlap for a positive time.
* Under a temporal buffer ``B`` (``rules.time_buffer_s > 0``) a pair of intervals that
  keeps the separation as planned is still reported, with rule ``"buffer"``, when some
  relative shift ``s`` of B's timeline within ``[-B, B]`` breaks it: the exact forbidden
  offsets of the two pieces of trajectory (:func:`~mctp.geometry.conflicts.exact.
  forbidden_offsets_many`, realised offset 0) meet ``[-B, B]``. ``shift_s`` is the
  smallest such shift and the times and distances are those of the shifted timeline;
  two station stays conflict when they come closer than ``B`` in time. This is exactly
  what the holding problem's widened sets forbid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from mctp.domain.types import ConflictRules
from mctp.errors import InputError
from mctp.geometry.conflicts.exact import (
    box_margin_m,
    check_rules,
    forbidden_offsets_many,
    quadric_range,
    slab_range,
    station_occupancy_conflict,
)
from mctp.geometry.flight.trajectory import Trajectory

#: What a drone can be doing during an interval of its timeline.
INTERVAL_KINDS = ("leg", "hover", "station")

#: Conflicting pieces closer than this in time (s) are one conflict.
_CONTIGUOUS_S = 1e-9


@dataclass(frozen=True)
class TimelineInterval:
    """What a drone does from ``t0_s`` to ``t1_s``: a ``leg``, a ``hover`` or ``station``."""

    kind: str
    label: str
    t0_s: float
    t1_s: float

    def __post_init__(self) -> None:
        if self.kind not in INTERVAL_KINDS:
            raise InputError(f"conflict report: interval '{self.label}': kind must be one "
                             f"of {', '.join(INTERVAL_KINDS)}, got {self.kind!r}")
        t0, t1 = float(self.t0_s), float(self.t1_s)
        if not (math.isfinite(t0) and math.isfinite(t1) and t0 <= t1):
            raise InputError(f"conflict report: interval '{self.label}': needs finite "
                             f"t0_s <= t1_s, got {self.t0_s!r}, {self.t1_s!r}")
        object.__setattr__(self, "t0_s", t0)
        object.__setattr__(self, "t1_s", t1)


class TimedUav(Protocol):
    """What :func:`conflict_report` needs of a drone."""

    id: str
    trajectory: Trajectory
    intervals: Sequence[Any]


@dataclass(frozen=True)
class UavTimeline:
    """A drone's whole timeline: its trajectory and what it does when.

    Parameters
    ----------
    id
        The drone's id.
    trajectory
        Positions in absolute time, hovering included.
    intervals
        :class:`TimelineInterval` or ``(kind, label, t0_s, t1_s)`` tuples.
    """

    id: str
    trajectory: Trajectory
    intervals: tuple[TimelineInterval, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "intervals", _intervals_of(self.intervals))


def _intervals_of(items: Sequence[Any]) -> tuple[TimelineInterval, ...]:
    out = []
    for item in items:
        if isinstance(item, TimelineInterval):
            out.append(item)
        else:
            kind, label, t0, t1 = item
            out.append(TimelineInterval(str(kind), str(label), t0, t1))
    return tuple(out)


@dataclass(frozen=True)
class Conflict:
    """One conflict between two drones.

    Parameters
    ----------
    uav_a, uav_b
        The drones' ids.
    kind_a, label_a, kind_b, label_b
        The intervals of each drone in conflict (``leg`` / ``hover`` / ``station``).
    rule
        ``"separation"`` (within the separation while flying or hovering) or
        ``"station"`` (two drones on one station).
    t_start_s, t_end_s
        When the conflict starts and ends.
    t_closest_s
        Time of the closest approach within the conflict.
    xyz_m
        Midpoint of the two drones at the closest approach.
    distance_m, horizontal_m, vertical_m
        3D, horizontal and vertical distance at the closest approach.
    shift_s
        ``0`` for a conflict as planned; for a ``"buffer"`` conflict the smallest shift
        of B's timeline relative to A's (within the buffer) that makes it one (the times
        and distances are then those of the shifted timeline).
    """

    uav_a: str
    uav_b: str
    kind_a: str
    label_a: str
    kind_b: str
    label_b: str
    rule: str
    t_start_s: float
    t_end_s: float
    t_closest_s: float
    xyz_m: tuple[float, float, float]
    distance_m: float
    horizontal_m: float
    vertical_m: float
    shift_s: float = 0.0

    def to_json(self) -> dict[str, Any]:
        """Return the conflict as a JSON-ready dict."""
        return {"uav_a": self.uav_a, "uav_b": self.uav_b, "kind_a": self.kind_a,
                "label_a": self.label_a, "kind_b": self.kind_b, "label_b": self.label_b,
                "rule": self.rule, "t_start_s": self.t_start_s, "t_end_s": self.t_end_s,
                "t_closest_s": self.t_closest_s, "xyz_m": list(self.xyz_m),
                "distance_m": self.distance_m, "horizontal_m": self.horizontal_m,
                "vertical_m": self.vertical_m, "shift_s": self.shift_s}


@dataclass(frozen=True)
class ConflictReport:
    """Every conflict of a timed plan, sorted by start time."""

    conflicts: tuple[Conflict, ...]

    @property
    def count(self) -> int:
        """Number of conflicts."""
        return len(self.conflicts)

    def __len__(self) -> int:
        return len(self.conflicts)

    def to_json(self) -> dict[str, Any]:
        """Return ``{"count": n, "conflicts": [...]}``."""
        return {"count": self.count, "conflicts": [c.to_json() for c in self.conflicts]}


@dataclass(frozen=True)
class _Timeline:
    """A drone's intervals as arrays, with the bounding box of each flying interval."""

    id: str
    trajectory: Trajectory
    flying: tuple[TimelineInterval, ...]
    flying_t: np.ndarray  # (k, 2)
    flying_lo: np.ndarray  # (k, 3)
    flying_hi: np.ndarray  # (k, 3)
    stations: tuple[TimelineInterval, ...]
    station_xyz: np.ndarray  # (s, 3): where the drone is at each station interval's start


def _timeline(uav: TimedUav) -> _Timeline:
    trajectory = uav.trajectory
    if not isinstance(trajectory, Trajectory):
        raise InputError(f"conflict report: uav '{uav.id}': trajectory must be a Trajectory")
    intervals = _intervals_of(uav.intervals)
    flying = tuple(i for i in intervals if i.kind != "station")
    stations = tuple(i for i in intervals if i.kind == "station")
    times = np.array([[i.t0_s, i.t1_s] for i in flying], dtype=float).reshape(-1, 2)
    if len(flying):
        # each interval's box: the positions at its ends and at the samples inside it
        # (those of _window_times), all in one position_at call
        t = trajectory.t_s
        first = np.searchsorted(t, times[:, 0], side="right")
        last = np.searchsorted(t, times[:, 1], side="left")
        windows = [np.concatenate(([t0], t[a:max(a, b)], [t1])) for (t0, t1), a, b in
                   zip(times.tolist(), first.tolist(), last.tolist(), strict=True)]
        starts = np.cumsum([0] + [len(w) for w in windows[:-1]])
        points = trajectory.position_at(np.concatenate(windows))
        lo = np.minimum.reduceat(points, starts, axis=0)
        hi = np.maximum.reduceat(points, starts, axis=0)
    else:
        lo = hi = np.empty((0, 3))
    station_xyz = trajectory.position_at(np.array([i.t0_s for i in stations], dtype=float))
    return _Timeline(str(uav.id), trajectory, flying, times, lo, hi, stations,
                     station_xyz.reshape(-1, 3))


def _window_times(trajectory: Trajectory, t0: float, t1: float) -> np.ndarray:
    """``t0``, ``t1`` and the trajectory's sample times between them, sorted."""
    t = trajectory.t_s
    return np.concatenate(([t0], t[(t > t0) & (t < t1)], [t1]))


def _pieces_in_conflict(a: Trajectory, b: Trajectory, t0: float, t1: float,
                        rules: ConflictRules) -> list[tuple[float, float, float]]:
    """Conflicts ``(start, end, t_closest)`` of two trajectories over ``[t0, t1]``."""
    times = np.union1d(_window_times(a, t0, t1), _window_times(b, t0, t1))
    if times.shape[0] == 1:
        times = np.array([t0, t1])
    rel = a.position_at(times) - b.position_at(times)
    start, step = rel[:-1], rel[1:] - rel[:-1]
    ring = slice(0, 2) if rules.shape == "cylinder" else slice(0, 3)
    lo, hi = quadric_range(start[:, ring], step[:, ring], rules.separation_m ** 2)
    lo, hi = np.maximum(lo, 0.0), np.minimum(hi, 1.0)
    if rules.shape == "cylinder":
        z_lo, z_hi = slab_range(start[:, 2], step[:, 2], rules.vertical_separation_m)
        lo, hi = np.maximum(lo, z_lo), np.minimum(hi, z_hi)
    hits = np.flatnonzero(lo <= hi)
    if hits.size == 0:
        return []
    span = np.diff(times)[hits]
    step2 = (step[hits] ** 2).sum(axis=1)
    vertex = -(start[hits] * step[hits]).sum(axis=1) / np.where(step2 > 0.0, step2, 1.0)
    s_close = np.clip(np.where(step2 > 0.0, vertex, lo[hits]), lo[hits], hi[hits])
    begin = times[hits] + lo[hits] * span
    end = times[hits] + hi[hits] * span
    closest = times[hits] + s_close * span
    gap2 = ((start[hits] + step[hits] * s_close[:, None]) ** 2).sum(axis=1)
    conflicts: list[tuple[float, float, float]] = []
    best = math.inf
    for k in range(hits.size):
        if conflicts and begin[k] <= conflicts[-1][1] + _CONTIGUOUS_S:
            first, _, t_best = conflicts[-1]
            if gap2[k] < best:
                best, t_best = float(gap2[k]), float(closest[k])
            conflicts[-1] = (first, float(end[k]), t_best)
        else:
            best = float(gap2[k])
            conflicts.append((float(begin[k]), float(end[k]), float(closest[k])))
    return conflicts


def _separation_conflict(a: _Timeline, b: _Timeline, ia: TimelineInterval,
                         ib: TimelineInterval, start: float, end: float,
                         t_closest: float, shift_s: float = 0.0) -> Conflict:
    """The conflict record; B's trajectory taken ``shift_s`` later (a buffer conflict)."""
    pa = a.trajectory.position_at(t_closest)
    pb = b.trajectory.position_at(t_closest - shift_s)
    delta = pa - pb
    return Conflict(a.id, b.id, ia.kind, ia.label, ib.kind, ib.label,
                    "separation" if shift_s == 0.0 else "buffer", start,
                    end, t_closest, tuple(float(v) for v in (pa + pb) / 2.0),
                    float(np.linalg.norm(delta)), float(np.hypot(delta[0], delta[1])),
                    float(abs(delta[2])), float(shift_s))


def _piece(trajectory: Trajectory, interval: TimelineInterval) -> Trajectory:
    """The part of ``trajectory`` over ``interval`` (absolute time)."""
    times = np.unique(_window_times(trajectory, interval.t0_s, interval.t1_s))
    return Trajectory(times, trajectory.position_at(times))


def _pair_conflicts(a: _Timeline, b: _Timeline, rules: ConflictRules,
                    margin: np.ndarray, buffered: list) -> list[Conflict]:
    """Conflicts of two drones as planned; interval pairs that keep the separation but
    may not under the buffer are appended to ``buffered`` as ``(ia, ib)`` indices."""
    out: list[Conflict] = []
    buffer_s = float(rules.time_buffer_s)
    if a.flying and b.flying:
        lo = np.maximum(a.flying_t[:, None, 0], b.flying_t[None, :, 0])
        hi = np.minimum(a.flying_t[:, None, 1], b.flying_t[None, :, 1])
        near = ((a.flying_lo[:, None, :] <= b.flying_hi[None, :, :] + margin)
                & (b.flying_lo[None, :, :] <= a.flying_hi[:, None, :] + margin)).all(axis=2)
        for ka, kb in zip(*np.nonzero((lo <= hi + buffer_s) & near), strict=True):
            ia, ib = a.flying[ka], b.flying[kb]
            found = [] if lo[ka, kb] > hi[ka, kb] else _pieces_in_conflict(
                a.trajectory, b.trajectory, float(lo[ka, kb]), float(hi[ka, kb]), rules)
            for start, end, t_closest in found:
                out.append(_separation_conflict(a, b, ia, ib, start, end, t_closest))
            if not found and buffer_s > 0:
                buffered.append((int(ka), int(kb)))
    for ia, pa in zip(a.stations, a.station_xyz, strict=True):
        for ib, pb in zip(b.stations, b.station_xyz, strict=True):
            start, end = max(ia.t0_s, ib.t0_s), min(ia.t1_s, ib.t1_s)
            if end <= start - buffer_s:
                continue
            if station_occupancy_conflict(pa, pb):
                delta = pa - pb
                shift = 0.0 if end > start else (
                    ia.t1_s - ib.t0_s if ia.t1_s <= ib.t0_s else ia.t0_s - ib.t1_s)
                out.append(Conflict(a.id, b.id, ia.kind, ia.label, ib.kind, ib.label,
                                    "station" if end > start else "buffer", min(start, end),
                                    max(start, end), min(start, end),
                                    tuple(float(v) for v in (pa + pb) / 2.0),
                                    float(np.linalg.norm(delta)),
                                    float(np.hypot(delta[0], delta[1])), float(abs(delta[2])),
                                    float(shift)))
    return out


def _buffer_conflicts(a: _Timeline, b: _Timeline, pairs: list[tuple[int, int]],
                      sets: list[np.ndarray], rules: ConflictRules) -> list[Conflict]:
    """The buffer conflicts among interval pairs ``pairs`` of drones ``a`` and ``b``,
    given the forbidden offsets of their pieces (realised offset 0)."""
    buffer_s = float(rules.time_buffer_s)
    out = []
    for (ka, kb), intervals in zip(pairs, sets, strict=True):
        inside = intervals[(intervals[:, 0] <= buffer_s - 1e-6)
                           & (intervals[:, 1] >= -buffer_s + 1e-6)]
        if not len(inside):
            continue
        # the smallest shift that breaks the separation (0 is outside every interval)
        ends = np.concatenate([inside[:, 0], inside[:, 1]])
        ends = ends[np.abs(ends) <= buffer_s]
        shift = float(ends[np.argmin(np.abs(ends))]) if len(ends) else float(
            np.clip(inside[0, 0], -buffer_s, buffer_s))
        ia, ib = a.flying[ka], b.flying[kb]
        lo, hi = max(ia.t0_s, ib.t0_s + shift), min(ia.t1_s, ib.t1_s + shift)
        moved = b.trajectory.shifted(shift)
        found = _pieces_in_conflict(a.trajectory, moved, lo, hi, rules) if lo <= hi else []
        start, end, t_closest = found[0] if found else (lo, hi, 0.5 * (lo + hi))
        out.append(_separation_conflict(a, b, ia, ib, start, end, t_closest, shift))
    return out


def conflict_report(uavs: Sequence[TimedUav], rules: ConflictRules) -> ConflictReport:
    """Find every conflict between two drones of a timed plan, exactly.

    Parameters
    ----------
    uavs
        Drones, each with ``id``, ``trajectory`` (absolute time, hovering included) and
        ``intervals`` (``(kind, label, t0_s, t1_s)`` with kind ``leg``, ``hover`` or
        ``station``); see the module notes for what conflicts.
    rules
        Separation rules (with ``time_buffer_s``: conflicts under any relative shift of
        two timelines within the buffer, rule ``"buffer"``).

    Returns
    -------
    ConflictReport
        The conflicts sorted by start time, then drones.
    """
    check_rules(rules)
    timelines = [_timeline(uav) for uav in uavs]
    ids = [t.id for t in timelines]
    if len(set(ids)) != len(ids):
        raise InputError("conflict report: uav ids must be distinct")
    margin = box_margin_m(rules)
    conflicts: list[Conflict] = []
    waiting: list[tuple[_Timeline, _Timeline, list[tuple[int, int]]]] = []
    for k, a in enumerate(timelines):
        for b in timelines[k + 1:]:
            buffered: list[tuple[int, int]] = []
            conflicts.extend(_pair_conflicts(a, b, rules, margin, buffered))
            if buffered:
                waiting.append((a, b, buffered))
    if waiting:  # one batch of exact forbidden offsets for every piece pair
        pieces = [(_piece(a.trajectory, a.flying[ka]), _piece(b.trajectory, b.flying[kb]))
                  for a, b, pairs in waiting for ka, kb in pairs]
        sets = iter(forbidden_offsets_many(pieces, rules))
        for a, b, pairs in waiting:
            conflicts.extend(_buffer_conflicts(a, b, pairs, [next(sets) for _ in pairs],
                                               rules))
    conflicts.sort(key=lambda c: (c.t_start_s, c.uav_a, c.uav_b, c.label_a, c.label_b))
    return ConflictReport(tuple(conflicts))
