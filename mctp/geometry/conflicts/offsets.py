"""Conflicts between drones: forbidden departure offsets, hovers, stations, the grid, reports.

The rules (:class:`~mctp.scenario.definition.ConflictRules`): two drones conflict when closer than
``separation_m`` in 3D (``shape = "sphere"``, the paper's rule b), or closer than
``separation_m`` horizontally and ``vertical_separation_m`` vertically (``shape =
"cylinder"``). Tangential contact (exactly at the separation) counts as a conflict, so
every forbidden set is a union of closed intervals.

What the lower level uses:

* :func:`forbidden_offsets` (``exact`` mode): the departure offsets ``d`` (B departs
  ``d`` s after A) at which two legs come within the separation, as sorted disjoint
  closed intervals, exact for piecewise-linear trajectories
  (:mod:`mctp.geometry.conflicts.exact` explains the method).
* :func:`leg_hover_window`: when a leg is within separation of a hover point, relative
  to its departure; the hover ``[s, s + L]`` and the leg departing at ``D`` are apart when
  ``D + v <= s`` or ``D + u >= s + L`` for each window ``[u, v]``.
* :func:`hovers_conflict`: two hovers that must not overlap in time (rule a is the
  same point); :func:`station_occupancy_conflict`: two drones that must not be on a
  station at the same time (the same station).
* :func:`grid_forbidden_offsets` (``grid`` mode, the paper's eq. 8): conflicting
  departure differences in whole ``dt_s`` steps; :func:`compare_grid_to_exact` counts
  what the grid misses.
* :class:`ForbiddenOffsetCache`: all of these per leg key, computed once, widened by
  the rules' ``time_buffer_s`` (:func:`widen_intervals`, :func:`widen_steps`).

**The temporal buffer.** With ``rules.time_buffer_s = B > 0`` every forbidden set is
widened by ``B`` on both sides (leg-leg offsets, leg-hover windows, and the stays that
must not overlap must lie ``B`` apart), so a plan whose every realised offset lies
outside the widened sets keeps the separation under any relative shift of two drones'
whole timelines within ``[-B, B]``: per-drone timing errors within ``[-B/2, B/2]``.
The raw geometric functions (:func:`forbidden_offsets`, ...) never apply it.

:func:`conflict_report` checks a timed plan and lists every conflict exactly.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable, Iterable, Sequence

import numpy as np

from mctp.domain.types import ConflictRules
from mctp.geometry.conflicts.exact import (
    MERGE_GAP_S,
    SegmentTable,
    box_margin_m,
    check_point,
    check_rules,
    forbidden_offsets,
    forbidden_offsets_from_tables,
    forbidden_offsets_indexed,
    forbidden_offsets_many,
    hovers_conflict,
    leg_hover_window,
    points_conflict_matrix,
    station_occupancy_conflict,
    union_of_intervals,
)
from mctp.geometry.conflicts.grid import (
    GridComparison,
    compare_grid_to_exact,
    grid_forbidden_offsets,
    grid_leg_hover_steps,
    offset_steps,
)
from mctp.geometry.conflicts.report import (
    Conflict,
    ConflictReport,
    TimedUav,
    TimelineInterval,
    UavTimeline,
    conflict_report,
)
from mctp.geometry.flight.trajectory import Trajectory

__all__ = [
    "MERGE_GAP_S", "Conflict", "ConflictReport", "ForbiddenOffsetCache", "GridComparison",
    "SegmentTable", "TimedUav", "TimelineInterval", "UavTimeline", "compare_grid_to_exact",
    "conflict_report", "forbidden_offsets", "forbidden_offsets_from_tables",
    "forbidden_offsets_indexed", "forbidden_offsets_many", "grid_forbidden_offsets",
    "grid_leg_hover_steps", "hovers_conflict", "leg_hover_window", "offset_steps",
    "points_conflict_matrix",
    "reversed_offsets", "station_occupancy_conflict", "union_of_intervals",
    "widen_intervals", "widen_steps",
]


def widen_intervals(intervals: np.ndarray, buffer_s: float) -> np.ndarray:
    """Closed intervals ``(k, 2)`` grown by ``buffer_s`` on both sides, merged (read-only).

    The forbidden set under a temporal buffer: an offset outside the result lies at least
    ``buffer_s`` outside every original interval.
    """
    array = np.asarray(intervals, dtype=float).reshape(-1, 2)
    if buffer_s <= 0 or array.shape[0] == 0:
        return intervals
    return union_of_intervals(array + np.array([-buffer_s, buffer_s]))


def widen_steps(steps: np.ndarray, buffer_s: float, dt_s: float) -> np.ndarray:
    """Grid steps ``c`` grown by ``ceil(buffer_s / dt_s)`` steps on both sides (read-only).

    The grid twin of :func:`widen_intervals`: every step within the buffer of a
    forbidden step is forbidden too.
    """
    steps = np.asarray(steps, dtype=np.int64)
    reach = int(np.ceil(buffer_s / dt_s - 1e-9)) if buffer_s > 0 else 0
    if reach == 0 or steps.size == 0:
        return steps
    grown = np.unique((steps[:, None] + np.arange(-reach, reach + 1)[None, :]).ravel())
    grown.setflags(write=False)
    return grown


def reversed_offsets(intervals: np.ndarray) -> np.ndarray:
    """The forbidden set of ``(b, a)`` from that of ``(a, b)``: ``-intervals[::-1, ::-1]``.

    B departing ``d`` after A is A departing ``-d`` after B. Works for whole steps
    (a 1D array of grid offsets) too.
    """
    array = np.asarray(intervals)
    flipped = np.ascontiguousarray(-array[::-1, ::-1] if array.ndim == 2 else -array[::-1])
    flipped.setflags(write=False)
    return flipped


def _exact_key(rules: ConflictRules) -> tuple:
    """The part of ``rules`` that exact forbidden sets depend on."""
    check_rules(rules)
    vertical = rules.vertical_separation_m if rules.shape == "cylinder" else None
    return ("exact", rules.separation_m, rules.shape, vertical)


def _grid_key(rules: ConflictRules) -> tuple:
    """The part of ``rules`` that grid forbidden steps depend on."""
    return (*_exact_key(rules)[1:], "grid", rules.dt_s)


class ForbiddenOffsetCache:
    """Forbidden sets of legs, computed once per ``(leg key a, leg key b, rules)``.

    Legs are reused across thousands of plans, so each leg pair's set is computed the
    first time it is asked for and kept. The set of ``(b, a)`` is derived from that of
    ``(a, b)`` (:func:`reversed_offsets`), so only one orientation is computed. Only the
    fields of the rules that a set depends on are part of its key (``dt_s`` and ``mode``
    do not change exact sets).

    Parameters
    ----------
    leg_trajectory
        Returns the leg trajectory of a key, e.g. ``lambda key: flight_data.leg(*key)``
        with keys ``(k, j)``. Each key's trajectory is fetched and cut into segments once.

    Examples
    --------
    >>> cache = ForbiddenOffsetCache(lambda key: flight_data.leg(*key))  # doctest: +SKIP
    >>> cache.offsets((0, 12), (3, 40), rules)  # doctest: +SKIP
    """

    def __init__(self, leg_trajectory: Callable[[Hashable], Trajectory]) -> None:
        self._leg_trajectory = leg_trajectory
        self._legs: dict[Hashable, Trajectory] = {}
        self._tables: dict[Hashable, SegmentTable] = {}
        self._sets: dict[tuple, np.ndarray] = {}
        self._boxes: dict[Hashable, tuple[np.ndarray, np.ndarray]] = {}
        self.hits = 0
        self.misses = 0

    def __len__(self) -> int:
        return len(self._sets)

    def leg(self, key: Hashable) -> Trajectory:
        """The trajectory of leg ``key`` (fetched once)."""
        if key not in self._legs:
            trajectory = self._leg_trajectory(key)
            if not isinstance(trajectory, Trajectory):
                raise TypeError(f"forbidden-offset cache: leg {key!r} is a "
                                f"{type(trajectory).__name__}, not a Trajectory")
            self._legs[key] = trajectory
        return self._legs[key]

    def _table(self, key: Hashable) -> SegmentTable:
        if key not in self._tables:
            self._tables[key] = SegmentTable.from_trajectory(self.leg(key))
        return self._tables[key]

    def _lookup(self, key: tuple) -> np.ndarray | None:
        """The cached set of ``key``, or of its reverse turned round, else ``None``."""
        found = self._sets.get(key)
        if found is not None:
            self.hits += 1
            return found
        kind, a, b, rules_key = key
        found = self._sets.get((kind, b, a, rules_key))
        if found is not None:
            self.hits += 1
            return reversed_offsets(found)
        return None

    def offsets(self, key_a: Hashable, key_b: Hashable, rules: ConflictRules) -> np.ndarray:
        """:func:`forbidden_offsets` of legs ``key_a`` and ``key_b`` (B departs ``d`` later),
        widened by ``rules.time_buffer_s``."""
        return self.offsets_many([(key_a, key_b)], rules)[0]

    def offsets_many(self, pairs: Iterable[tuple[Hashable, Hashable]], rules: ConflictRules
                     ) -> list[np.ndarray]:
        """:meth:`offsets` of many leg-key pairs; the missing ones computed in one batch.

        The geometric sets are cached; with ``rules.time_buffer_s > 0`` each is returned
        widened by it (:func:`widen_intervals`).
        """
        raw = self._offsets_raw(pairs, rules)
        buffer_s = float(rules.time_buffer_s)
        if buffer_s <= 0:
            return raw
        return [widen_intervals(intervals, buffer_s) for intervals in raw]

    def _offsets_raw(self, pairs: Iterable[tuple[Hashable, Hashable]], rules: ConflictRules
                     ) -> list[np.ndarray]:
        """The geometric (unbuffered) sets of :meth:`offsets_many`."""
        rules_key = _exact_key(rules)
        pairs = list(pairs)
        out: list[np.ndarray | None] = []
        todo: dict[tuple, list[int]] = {}
        for number, (key_a, key_b) in enumerate(pairs):
            key = ("offsets", key_a, key_b, rules_key)
            found = self._lookup(key)
            if found is None and ("offsets", key_b, key_a, rules_key) in todo:
                todo[("offsets", key_b, key_a, rules_key)].append(~number)
            elif found is None:
                todo.setdefault(key, []).append(number)
            out.append(found)
        if todo:
            keys = list(todo)
            self.misses += len(keys)
            computed = forbidden_offsets_from_tables(
                [(self._table(k[1]), self._table(k[2])) for k in keys], rules)
            for key, intervals in zip(keys, computed, strict=True):
                self._sets[key] = intervals
                for number in todo[key]:
                    if number >= 0:
                        out[number] = intervals
                    else:
                        out[~number] = reversed_offsets(intervals)
        return out  # type: ignore[return-value]

    def grid_steps(self, key_a: Hashable, key_b: Hashable, rules: ConflictRules
                   ) -> np.ndarray:
        """:func:`grid_forbidden_offsets` of legs ``key_a`` and ``key_b``, widened by
        ``rules.time_buffer_s`` (:func:`widen_steps`)."""
        key = ("grid", key_a, key_b, _grid_key(rules))
        found = self._lookup(key)
        if found is None:
            self.misses += 1
            found = grid_forbidden_offsets(self.leg(key_a), self.leg(key_b), rules)
            self._sets[key] = found
        return widen_steps(found, float(rules.time_buffer_s), float(rules.dt_s))

    def _hover(self, kind: str, key: Hashable, point, rules: ConflictRules, rules_key: tuple,
               compute: Callable) -> np.ndarray:
        """The cached ``compute(leg, point, rules)`` of leg ``key`` against ``point``."""
        xyz = tuple(float(v) for v in check_point(point, "point"))
        cache_key = (kind, key, xyz, rules_key)
        found = self._sets.get(cache_key)
        if found is not None:
            self.hits += 1
            return found
        self.misses += 1
        found = compute(self.leg(key), xyz, rules)
        self._sets[cache_key] = found
        return found

    def leg_box(self, key: Hashable) -> tuple[np.ndarray, np.ndarray]:
        """The axis-aligned bounding box ``(lo, hi)`` of leg ``key``'s samples."""
        found = self._boxes.get(key)
        if found is None:
            xyz = self.leg(key).xyz_m
            found = self._boxes[key] = (xyz.min(axis=0), xyz.max(axis=0))
        return found

    def near_points(self, keys: list, points: np.ndarray, rules: ConflictRules,
                    mask: np.ndarray | None = None) -> np.ndarray:
        """Bool ``(len(keys), n)``: the ``points`` ``(n, 3)`` that each leg of ``keys`` may
        come within the separation of (its bounding box grown by the separation: a broad
        phase, never a false no), as one array operation.

        ``mask``: bool ``(len(keys), n)``, the only pairs to test (the others are
        ``False``; the legs of rows without one are not fetched).
        """
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        if not keys or not len(pts):
            return np.zeros((len(keys), len(pts)), dtype=bool)
        rows = range(len(keys)) if mask is None else np.flatnonzero(mask.any(axis=1))
        boxes = [self.leg_box(keys[k]) for k in rows]
        margin = box_margin_m(rules)
        lo = np.array([box[0] for box in boxes]).reshape(-1, 3) - margin
        hi = np.array([box[1] for box in boxes]).reshape(-1, 3) + margin
        if mask is None:
            return ((pts[None] >= lo[:, None, :]) & (pts[None] <= hi[:, None, :])).all(axis=2)
        row = np.full(len(keys), -1, dtype=np.int64)
        row[rows] = np.arange(len(rows))
        leg, point = np.nonzero(mask)
        near = np.zeros(mask.shape, dtype=bool)
        near[leg, point] = ((pts[point] >= lo[row[leg]]) & (pts[point] <= hi[row[leg]])).all(
            axis=1)
        return near

    def near_segments(self, key: Hashable, points: np.ndarray, rules: ConflictRules
                      ) -> np.ndarray:
        """Bool mask of ``points`` ``(n, 3)`` within the separation, per axis, of the box of
        one of leg ``key``'s segments: a finer broad phase than :meth:`near_points`,
        never a false no either (the leg is on its segments)."""
        table = self._table(key)
        margin = box_margin_m(rules) + 1e-6  # a little wider than the exact test: rounding
        pts = np.asarray(points, dtype=float).reshape(-1, 3)
        lo, hi = table.box_lo_m - margin, table.box_hi_m + margin
        return ((pts[:, None, :] >= lo[None]) & (pts[:, None, :] <= hi[None])).all(
            axis=2).any(axis=1)

    def hover_window(self, key: Hashable, point: Sequence[float] | np.ndarray,
                     rules: ConflictRules) -> np.ndarray:
        """:func:`leg_hover_window` of leg ``key`` against a hover at ``point``, widened
        by ``rules.time_buffer_s``."""
        return widen_intervals(self._hover("hover", key, point, rules, _exact_key(rules),
                                           leg_hover_window), float(rules.time_buffer_s))

    def grid_hover_steps(self, key: Hashable, point: Sequence[float] | np.ndarray,
                         rules: ConflictRules) -> np.ndarray:
        """:func:`grid_leg_hover_steps` of leg ``key`` against a hover at ``point``,
        widened by ``rules.time_buffer_s``."""
        return widen_steps(self._hover("grid-hover", key, point, rules, _grid_key(rules),
                                       grid_leg_hover_steps), float(rules.time_buffer_s),
                           float(rules.dt_s))
