"""Exact conflicts between piecewise-linear trajectories: forbidden departure offsets.

Two drones conflict when they come within the separation of :class:`~mctp.scenario.definition.
ConflictRules` while both are flying: closer than ``separation_m`` in 3D
(``shape = "sphere"``, the paper's rule b), or closer than ``separation_m`` horizontally
*and* than ``vertical_separation_m`` vertically (``shape = "cylinder"``).

**Tangential contact counts as a conflict.** Every set here is closed: a distance of
exactly the separation is a conflict, and forbidden sets are unions of closed intervals
``[lo, hi]``. A lower level that keeps an offset outside the open interior is therefore
never closer than the separation.

Forbidden offsets, the method. Let drone A fly trajectory ``a`` and drone B fly ``b``,
B departing ``d`` seconds after A, so that B is at ``b.position_at(t - d)`` at time
``t``. For a segment ``i`` of ``a`` (start time ``ta``, duration ``Ta``, start point
``pa``, velocity ``va``) and a segment ``j`` of ``b`` (``tb``, ``Tb``, ``pb``, ``vb``),
put ``u = t - ta`` and ``w = t - d - tb``. Both segments are active on the rectangle
``[0, Ta] x [0, Tb]`` of ``(u, w)``, the offset is ``d = ta - tb + u - w`` and the
relative position ``pa - pb + va u - vb w`` is affine in ``(u, w)``; "within the
separation" is a convex set there (an ellipse, a strip, or everything, and for the
cylinder that intersected with a linear slab). The offsets of the pair are the
projection of that convex set on ``u - w``: one interval, whose ends are the extremes
of ``u - w`` over it, found in closed form among

* the ends of the parts of the rectangle's four edges that are inside the set (this
  covers the rectangle's corners and the edge crossings of the ellipse),
* for the cylinder, the ends of the parts of the slab's two boundary lines that are
  inside the rectangle and the ellipse,
* the two tangent points of the ellipse in the ``u - w`` direction (computed from the
  relative velocity: for fixed ``d`` the closest approach on the infinite lines is a
  quadratic in ``d``), when they lie in the rectangle and the slab.

A broad phase keeps only the segment pairs whose bounding boxes come within the
separation (per axis; the vertical separation for the cylinder): first the whole
trajectories, for all pairs at once, then chunks of :data:`CHUNK_SEGMENTS` consecutive
segments, then segments. The offset is free, so any two segments can be flown at the
same time for some offset; each pair's offset window ``[ta - tb - Tb, ta + Ta - tb]``
is the rectangle above. The chunk and segment levels are one compiled (numba) loop over
the trajectory pairs (one numpy call per trajectory pair costs far more on many drones,
``benchmarks/conflicts.py``). The exact step is vectorised with numpy over batches of
segment pairs. The union of the pairs' intervals, with gaps shorter than
:data:`MERGE_GAP_S` closed, is the forbidden set.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numba import njit

from mctp.domain.types import ConflictRules, within
from mctp.errors import InputError
from mctp.geometry.flight.trajectory import Trajectory

#: Gaps between forbidden intervals shorter than this (s) are closed when merging, so
#: that rounding never leaves a sliver of "allowed" offsets between two segment pairs.
MERGE_GAP_S = 1e-6

#: Consecutive segments grouped into one bounding box by the first broad-phase level.
CHUNK_SEGMENTS = 16

#: Segment pairs sent to the exact step at once (bounds the temporary memory).
BATCH_PAIRS = 1 << 17

#: Trajectory pairs sent to the broad phase at once (bounds its output).
BATCH_TRAJECTORY_PAIRS = 4096

#: A squared displacement below this (m^2) along an edge counts as none.
_STILL_M2 = 1e-18

#: A squared speed below this ((m/s)^2) counts as none.
_STILL_MPS2 = 1e-18

#: Relative motion over a segment pair shorter than this (m) counts as none: the set of
#: the pair is then a strip, whose extremes the rectangle's edges give, and the
#: direction of a relative velocity that small would be mostly rounding.
_STILL_RELATIVE_M = 1e-6

_COLUMNS = 8  # packed segment columns: t0, duration, start xyz, velocity xyz


@dataclass(frozen=True)
class SegmentTable:
    """A trajectory cut into linear segments, with bounding boxes for the broad phase.

    A single-sample trajectory is one segment of zero duration.

    Parameters
    ----------
    packed
        ``(n, 8)`` per segment: start time (s), duration (s), start position (m, 3),
        velocity (m/s, 3).
    box_lo_m, box_hi_m
        ``(n, 3)`` corners of each segment's bounding box.
    chunk_lo_m, chunk_hi_m
        ``(c, 3)`` bounding boxes of chunks of :data:`CHUNK_SEGMENTS` segments.
    lo_m, hi_m
        ``(3,)`` corners of the whole trajectory's bounding box.
    """

    packed: np.ndarray
    box_lo_m: np.ndarray
    box_hi_m: np.ndarray
    chunk_lo_m: np.ndarray
    chunk_hi_m: np.ndarray
    lo_m: np.ndarray
    hi_m: np.ndarray

    def __post_init__(self) -> None:
        for name in ("packed", "box_lo_m", "box_hi_m", "chunk_lo_m", "chunk_hi_m", "lo_m",
                     "hi_m"):
            getattr(self, name).setflags(write=False)

    @classmethod
    def from_trajectory(cls, trajectory: Trajectory) -> SegmentTable:
        """Cut ``trajectory`` into its segments."""
        t = trajectory.t_s
        xyz = trajectory.xyz_m
        if t.shape[0] == 1:
            packed = np.concatenate(([t[0], 0.0], xyz[0], np.zeros(3)))[None, :]
            lo = hi = xyz[:1].copy()
        else:
            duration = np.diff(t)
            velocity = np.diff(xyz, axis=0) / duration[:, None]
            packed = np.column_stack((t[:-1], duration, xyz[:-1], velocity))
            lo = np.minimum(xyz[:-1], xyz[1:])
            hi = np.maximum(xyz[:-1], xyz[1:])
        starts = np.arange(0, lo.shape[0], CHUNK_SEGMENTS)
        return cls(packed, lo, hi, np.minimum.reduceat(lo, starts, axis=0),
                   np.maximum.reduceat(hi, starts, axis=0), lo.min(axis=0), hi.max(axis=0))

    @property
    def n_segments(self) -> int:
        """Number of segments."""
        return self.packed.shape[0]


def check_rules(rules: ConflictRules) -> None:
    """Raise :class:`InputError` unless ``rules`` is a :class:`ConflictRules`."""
    if not isinstance(rules, ConflictRules):
        raise InputError(f"conflicts: rules must be a ConflictRules, got "
                         f"{type(rules).__name__}")


def box_margin_m(rules: ConflictRules) -> np.ndarray:
    """Per-axis distance (m) under which two points can conflict: the broad-phase margin."""
    vertical = rules.vertical_separation_m if rules.shape == "cylinder" else rules.separation_m
    return np.array([rules.separation_m, rules.separation_m, vertical])


def check_point(point: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    """Return ``point`` as a finite float (3,) array, or raise :class:`InputError`."""
    array = np.asarray(point, dtype=float)
    if array.shape != (3,) or not np.isfinite(array).all():
        raise InputError(f"conflicts: {name} must be a finite [x, y, z] point, got "
                         f"{np.asarray(point).tolist()!r}")
    return array


# --- exact step -------------------------------------------------------------------------


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of two (N, k) arrays."""
    return np.einsum("ij,ij->i", a, b)


def quadric_range(p: np.ndarray, q: np.ndarray, r2: float) -> tuple[np.ndarray, np.ndarray]:
    """Range of ``s`` with ``|p + q s|^2 <= r2``, row-wise; ``lo > hi`` when empty.

    Rows with (almost) no ``q`` give ``(-inf, inf)`` when ``|p|^2 <= r2``, else empty.
    """
    qq = _dot(q, q)
    moving = qq > _STILL_M2
    safe = np.where(moving, qq, 1.0)
    centre = -_dot(p, q) / safe
    closest = p + q * centre[:, None]
    gap2 = r2 - _dot(closest, closest)
    half = np.sqrt(np.maximum(gap2, 0.0) / safe)
    inside_still = _dot(p, p) <= r2
    lo = np.where(moving, np.where(gap2 >= 0.0, centre - half, np.inf),
                  np.where(inside_still, -np.inf, np.inf))
    hi = np.where(moving, np.where(gap2 >= 0.0, centre + half, -np.inf),
                  np.where(inside_still, np.inf, -np.inf))
    return lo, hi


def slab_range(pz: np.ndarray, qz: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Range of ``s`` with ``|pz + qz s| <= h``, row-wise; ``lo > hi`` when empty."""
    moving = np.abs(qz) > math.sqrt(_STILL_M2)
    safe = np.where(moving, qz, 1.0)
    first = (-h - pz) / safe
    second = (h - pz) / safe
    inside_still = np.abs(pz) <= h
    lo = np.where(moving, np.minimum(first, second), np.where(inside_still, -np.inf, np.inf))
    hi = np.where(moving, np.maximum(first, second), np.where(inside_still, np.inf, -np.inf))
    return lo, hi


def box_range(start: np.ndarray, step: np.ndarray, size: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
    """Range of ``s`` with ``0 <= start + step s <= size``, row-wise (1D arrays).

    A ``step`` under ``1e-12`` counts as none.
    """
    moving = np.abs(step) > 1e-12
    safe = np.where(moving, step, 1.0)
    first = -start / safe
    second = (size - start) / safe
    inside_still = (start >= 0.0) & (start <= size)
    lo = np.where(moving, np.minimum(first, second), np.where(inside_still, -np.inf, np.inf))
    hi = np.where(moving, np.maximum(first, second), np.where(inside_still, np.inf, -np.inf))
    return lo, hi


def _extend(f_min: np.ndarray, f_max: np.ndarray, lo: np.ndarray, hi: np.ndarray,
            f_at_0: np.ndarray, f_slope: np.ndarray) -> None:
    """Widen ``[f_min, f_max]`` by ``f = f_at_0 + f_slope s`` at both ends of ``[lo, hi]``."""
    valid = lo <= hi
    ends_lo = np.where(valid, f_at_0 + f_slope * np.where(valid, lo, 0.0), np.inf)
    ends_hi = np.where(valid, f_at_0 + f_slope * np.where(valid, hi, 0.0), np.inf)
    np.minimum(f_min, np.minimum(ends_lo, ends_hi), out=f_min)
    np.maximum(f_max, np.maximum(np.where(valid, ends_lo, -np.inf),
                                 np.where(valid, ends_hi, -np.inf)), out=f_max)


def segment_pair_offsets(a: np.ndarray, b: np.ndarray, rules: ConflictRules
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Offset interval of each segment pair, exactly (see the module notes).

    Parameters
    ----------
    a, b
        ``(N, 8)`` packed segments (rows of :attr:`SegmentTable.packed`), paired by row.
    rules
        Separation rules.

    Returns
    -------
    lo, hi
        ``(N,)`` interval ends (s); ``lo > hi`` (``inf``, ``-inf``) where the pair never
        comes within the separation.
    """
    r2 = rules.separation_m ** 2
    cylinder = rules.shape == "cylinder"
    h = rules.vertical_separation_m
    ring = slice(0, 2) if cylinder else slice(0, 3)  # components of the distance test
    n = a.shape[0]
    t_a, dur_a, start_a, vel_a = a[:, 0], a[:, 1], a[:, 2:5], a[:, 5:8]
    t_b, dur_b, start_b, vel_b = b[:, 0], b[:, 1], b[:, 2:5], b[:, 5:8]
    c = start_a - start_b
    f_min = np.full(n, np.inf)
    f_max = np.full(n, -np.inf)

    # the rectangle's edges: w = 0, w = Tb (u from 0 to Ta); u = 0, u = Ta (w from 0 to Tb)
    move_a = vel_a * dur_a[:, None]
    move_b = -vel_b * dur_b[:, None]
    edge_p = np.concatenate((c, c + move_b, c, c + move_a))
    edge_q = np.concatenate((move_a, move_a, move_b, move_b))
    f_at_0 = np.concatenate((np.zeros(n), -dur_b, np.zeros(n), dur_a))
    f_slope = np.concatenate((dur_a, dur_a, -dur_b, -dur_b))
    lo, hi = quadric_range(edge_p[:, ring], edge_q[:, ring], r2)
    lo = np.maximum(lo, 0.0)
    hi = np.minimum(hi, 1.0)
    if cylinder:
        z_lo, z_hi = slab_range(edge_p[:, 2], edge_q[:, 2], h)
        lo = np.maximum(lo, z_lo)
        hi = np.minimum(hi, z_hi)
    for k in range(4):
        part = slice(k * n, (k + 1) * n)
        _extend(f_min, f_max, lo[part], hi[part], f_at_0[part], f_slope[part])

    # tangent points: for fixed f = u - w the closest approach of the infinite lines
    c_r, va_r, vb_r = c[:, ring], vel_a[:, ring], vel_b[:, ring]
    rel = va_r - vb_r
    rr = _dot(rel, rel)
    turning = rr * np.maximum(dur_a, dur_b) ** 2 > _STILL_RELATIVE_M ** 2
    safe = np.where(turning, rr, 1.0)[:, None]
    c_perp = c_r - rel * (_dot(c_r, rel)[:, None] / safe)
    va_perp = va_r - rel * (_dot(va_r, rel)[:, None] / safe)
    f_lo, f_hi = quadric_range(c_perp, va_perp, r2)
    for f in (f_lo, f_hi):
        finite = turning & np.isfinite(f)
        f_safe = np.where(finite, f, 0.0)
        w = -_dot(c_r + va_r * f_safe[:, None], rel) / safe[:, 0]
        u = w + f_safe
        ok = finite & (u >= 0.0) & (u <= dur_a) & (w >= 0.0) & (w <= dur_b)
        if cylinder:
            z = c[:, 2] + vel_a[:, 2] * u - vel_b[:, 2] * w
            ok &= np.abs(z) <= h
        np.minimum(f_min, np.where(ok, f_safe, np.inf), out=f_min)
        np.maximum(f_max, np.where(ok, f_safe, -np.inf), out=f_max)

    if cylinder:
        # the slab's boundary lines c_z + va_z u - vb_z w = +-h inside the rectangle
        g_u, g_w = vel_a[:, 2], -vel_b[:, 2]
        gg = g_u * g_u + g_w * g_w
        sloped = gg > _STILL_MPS2
        gg_safe = np.where(sloped, gg, 1.0)
        e_u, e_w = -g_w, g_u  # along the line
        for level in (h, -h):
            scale = (level - c[:, 2]) / gg_safe
            u0, w0 = g_u * scale, g_w * scale
            lo_u, hi_u = box_range(u0, e_u, dur_a)
            lo_w, hi_w = box_range(w0, e_w, dur_b)
            p = c_r + va_r * u0[:, None] - vb_r * w0[:, None]
            q = va_r * e_u[:, None] - vb_r * e_w[:, None]
            lo_q, hi_q = quadric_range(p, q, r2)
            lo = np.maximum(np.maximum(lo_u, lo_w), lo_q)
            hi = np.minimum(np.minimum(hi_u, hi_w), hi_q)
            lo, hi = np.where(sloped, lo, np.inf), np.where(sloped, hi, -np.inf)
            _extend(f_min, f_max, lo, hi, u0 - w0, e_u - e_w)

    base = t_a - t_b
    found = f_min <= f_max
    return np.where(found, base + f_min, np.inf), np.where(found, base + f_max, -np.inf)


# --- broad phase --------------------------------------------------------------------------


def _boxes_overlap(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray,
                   margin: np.ndarray) -> np.ndarray:
    """Whether boxes are within ``margin`` per axis (broadcasting over leading axes)."""
    return ((lo_a <= hi_b + margin) & (lo_b <= hi_a + margin)).all(axis=-1)


@njit(cache=True)
def _candidate_segment_pairs(table_a: np.ndarray, table_b: np.ndarray,
                             chunk_start: np.ndarray, chunk_lo: np.ndarray,
                             chunk_hi: np.ndarray, segment_start: np.ndarray,
                             box_lo: np.ndarray, box_hi: np.ndarray, margin: np.ndarray,
                             chunk: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Segment pairs whose boxes come within ``margin``, over stacked tables.

    For each pair ``p`` of tables ``(table_a[p], table_b[p])``: the chunk pairs whose
    boxes are within ``margin``, then the segment pairs within those. Returns the pair
    number and the stacked segment indices of each candidate.
    """
    capacity = 1024
    out_pair = np.empty(capacity, dtype=np.int64)
    out_a = np.empty(capacity, dtype=np.int64)
    out_b = np.empty(capacity, dtype=np.int64)
    count = 0
    for p in range(table_a.shape[0]):
        ta, tb = table_a[p], table_b[p]
        for ka in range(chunk_start[ta], chunk_start[ta + 1]):
            for kb in range(chunk_start[tb], chunk_start[tb + 1]):
                near = True
                for axis in range(3):
                    if (chunk_lo[ka, axis] > chunk_hi[kb, axis] + margin[axis]
                            or chunk_lo[kb, axis] > chunk_hi[ka, axis] + margin[axis]):
                        near = False
                        break
                if not near:
                    continue
                first_a = segment_start[ta] + (ka - chunk_start[ta]) * chunk
                first_b = segment_start[tb] + (kb - chunk_start[tb]) * chunk
                for ia in range(first_a, min(first_a + chunk, segment_start[ta + 1])):
                    for ib in range(first_b, min(first_b + chunk, segment_start[tb + 1])):
                        near = True
                        for axis in range(3):
                            if (box_lo[ia, axis] > box_hi[ib, axis] + margin[axis]
                                    or box_lo[ib, axis] > box_hi[ia, axis] + margin[axis]):
                                near = False
                                break
                        if not near:
                            continue
                        if count == capacity:
                            capacity *= 2
                            out_pair = np.concatenate((out_pair, np.empty_like(out_pair)))
                            out_a = np.concatenate((out_a, np.empty_like(out_a)))
                            out_b = np.concatenate((out_b, np.empty_like(out_b)))
                        out_pair[count] = p
                        out_a[count] = ia
                        out_b[count] = ib
                        count += 1
    return out_pair[:count], out_a[:count], out_b[:count]


@dataclass(frozen=True)
class _StackedTables:
    """Segment tables stacked into shared arrays, indexed by table number."""

    packed: np.ndarray
    box_lo_m: np.ndarray
    box_hi_m: np.ndarray
    segment_start: np.ndarray
    chunk_lo_m: np.ndarray
    chunk_hi_m: np.ndarray
    chunk_start: np.ndarray
    lo_m: np.ndarray
    hi_m: np.ndarray

    @classmethod
    def of(cls, tables: Sequence[SegmentTable]) -> _StackedTables:
        segments = np.array([t.n_segments for t in tables], dtype=np.int64)
        chunks = np.array([t.chunk_lo_m.shape[0] for t in tables], dtype=np.int64)
        return cls(np.concatenate([t.packed for t in tables]),
                   np.concatenate([t.box_lo_m for t in tables]),
                   np.concatenate([t.box_hi_m for t in tables]),
                   np.r_[0, np.cumsum(segments)],
                   np.concatenate([t.chunk_lo_m for t in tables]),
                   np.concatenate([t.chunk_hi_m for t in tables]),
                   np.r_[0, np.cumsum(chunks)],
                   np.array([t.lo_m for t in tables]), np.array([t.hi_m for t in tables]))


# --- unions of intervals ---------------------------------------------------------------------


@njit(cache=True)
def _merge_sorted(group: np.ndarray, lo: np.ndarray, hi: np.ndarray, gap: float
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge intervals sorted by (group, lo) into disjoint ones per group."""
    n = lo.shape[0]
    out_group = np.empty(n, dtype=np.int64)
    out_lo = np.empty(n)
    out_hi = np.empty(n)
    count = 0
    for i in range(n):
        if count > 0 and out_group[count - 1] == group[i] and lo[i] <= out_hi[count - 1] + gap:
            if hi[i] > out_hi[count - 1]:
                out_hi[count - 1] = hi[i]
        else:
            out_group[count] = group[i]
            out_lo[count] = lo[i]
            out_hi[count] = hi[i]
            count += 1
    return out_group[:count], out_lo[:count], out_hi[:count]


def merge_grouped_intervals(group: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                            n_groups: int, gap_s: float = MERGE_GAP_S) -> list[np.ndarray]:
    """Union of closed intervals per group.

    Parameters
    ----------
    group, lo, hi
        ``(N,)`` group index in ``0 .. n_groups - 1`` and interval ends of each interval.
    n_groups
        Number of groups.
    gap_s
        Gaps shorter than this are closed.

    Returns
    -------
    list of numpy.ndarray
        Per group, ``(k, 2)`` sorted disjoint intervals, read-only (views of one array).
    """
    order = np.lexsort((lo, group))
    merged_group, merged_lo, merged_hi = _merge_sorted(
        np.ascontiguousarray(group[order], dtype=np.int64), np.ascontiguousarray(lo[order]),
        np.ascontiguousarray(hi[order]), float(gap_s))
    pairs = np.column_stack((merged_lo, merged_hi))
    pairs.setflags(write=False)
    empty = pairs[:0]
    out = [empty] * n_groups
    if merged_group.size == 0:
        return out
    starts = np.flatnonzero(np.r_[True, merged_group[1:] != merged_group[:-1]])
    stops = np.r_[starts[1:], merged_group.size]
    for start, stop in zip(starts.tolist(), stops.tolist(), strict=True):
        out[int(merged_group[start])] = pairs[start:stop]
    return out


def union_of_intervals(intervals: np.ndarray, gap_s: float = MERGE_GAP_S) -> np.ndarray:
    """Union of closed intervals ``(k, 2)`` as sorted disjoint intervals (read-only)."""
    intervals = np.asarray(intervals, dtype=float).reshape(-1, 2)
    return merge_grouped_intervals(np.zeros(intervals.shape[0], dtype=np.int64),
                                   intervals[:, 0], intervals[:, 1], 1, gap_s)[0]


# --- public functions ---------------------------------------------------------------------


def forbidden_offsets_from_tables(pairs: Sequence[tuple[SegmentTable, SegmentTable]],
                                  rules: ConflictRules) -> list[np.ndarray]:
    """Forbidden offsets of many segment-table pairs, batched (see :func:`forbidden_offsets`).

    Parameters
    ----------
    pairs
        ``(a, b)`` segment tables.
    rules
        Separation rules.

    Returns
    -------
    list of numpy.ndarray
        Per pair, ``(k, 2)`` sorted disjoint closed intervals of offsets (s), read-only.
    """
    numbers: dict[int, int] = {}
    tables: list[SegmentTable] = []
    for pair in pairs:
        for table in pair:
            if id(table) not in numbers:
                numbers[id(table)] = len(tables)
                tables.append(table)
    index_a = np.array([numbers[id(a)] for a, _ in pairs], dtype=np.int64)
    index_b = np.array([numbers[id(b)] for _, b in pairs], dtype=np.int64)
    return forbidden_offsets_indexed(tables, index_a, index_b, rules)


def forbidden_offsets_indexed(tables: Sequence[SegmentTable], index_a: np.ndarray,
                              index_b: np.ndarray, rules: ConflictRules) -> list[np.ndarray]:
    """Forbidden offsets of the pairs ``(tables[index_a[p]], tables[index_b[p]])``.

    The fastest entry for many pairs: the whole trajectories' boxes are tested for all
    pairs at once, the broad phase (compiled) runs over blocks of pairs and the exact
    step over batches of segment pairs.

    Parameters
    ----------
    tables
        Segment tables.
    index_a, index_b
        ``(P,)`` table numbers of each pair's A and B.
    rules
        Separation rules.

    Returns
    -------
    list of numpy.ndarray
        Per pair, ``(k, 2)`` sorted disjoint closed intervals of offsets (s), read-only.
    """
    check_rules(rules)
    margin = box_margin_m(rules)
    index_a = np.asarray(index_a, dtype=np.int64)
    index_b = np.asarray(index_b, dtype=np.int64)
    if index_a.shape != index_b.shape or index_a.ndim != 1:
        raise ValueError("forbidden offsets: index_a and index_b must be equal-length 1D")
    if index_a.size == 0:
        return []
    stack = _StackedTables.of(tables)
    near = np.flatnonzero(_boxes_overlap(stack.lo_m[index_a], stack.hi_m[index_a],
                                         stack.lo_m[index_b], stack.hi_m[index_b], margin))
    lo_parts = [np.zeros(0)]
    hi_parts = [np.zeros(0)]
    group_parts = [np.zeros(0, dtype=np.int64)]
    for first in range(0, near.size, BATCH_TRAJECTORY_PAIRS):
        block = near[first:first + BATCH_TRAJECTORY_PAIRS]
        local, seg_a, seg_b = _candidate_segment_pairs(
            index_a[block], index_b[block], stack.chunk_start, stack.chunk_lo_m,
            stack.chunk_hi_m, stack.segment_start, stack.box_lo_m, stack.box_hi_m, margin,
            CHUNK_SEGMENTS)
        group = block[local]
        for start in range(0, group.size, BATCH_PAIRS):
            part = slice(start, start + BATCH_PAIRS)
            lo, hi = segment_pair_offsets(stack.packed[seg_a[part]], stack.packed[seg_b[part]],
                                          rules)
            found = lo <= hi
            lo_parts.append(lo[found])
            hi_parts.append(hi[found])
            group_parts.append(group[part][found])
    return merge_grouped_intervals(np.concatenate(group_parts), np.concatenate(lo_parts),
                                   np.concatenate(hi_parts), index_a.size)


def forbidden_offsets_many(pairs: Sequence[tuple[Trajectory, Trajectory]],
                           rules: ConflictRules) -> list[np.ndarray]:
    """:func:`forbidden_offsets` of many trajectory pairs, batched.

    Each distinct trajectory object is cut into segments once.
    """
    tables: dict[int, SegmentTable] = {}
    table_pairs = []
    for a, b in pairs:
        for trajectory in (a, b):
            if id(trajectory) not in tables:
                tables[id(trajectory)] = SegmentTable.from_trajectory(trajectory)
        table_pairs.append((tables[id(a)], tables[id(b)]))
    return forbidden_offsets_from_tables(table_pairs, rules)


def forbidden_offsets(a: Trajectory, b: Trajectory, rules: ConflictRules) -> np.ndarray:
    """Departure offsets at which two trajectories come within the separation.

    Drone B flies ``b`` departing ``d`` seconds after drone A flies ``a``: at time ``t``
    A is at ``a.position_at(t)`` and B at ``b.position_at(t - d)``. They conflict at
    ``d`` when, at some ``t`` at which both are flying (``t`` in ``a``'s time span and
    ``t - d`` in ``b``'s), they are within the separation (tangential contact included).

    Parameters
    ----------
    a, b
        Trajectories, positions linear in time between samples.
    rules
        Separation rules (``separation_m``, ``shape``, ``vertical_separation_m``).

    Returns
    -------
    numpy.ndarray
        ``(k, 2)`` sorted disjoint closed intervals ``[lo, hi]`` of ``d`` (s), read-only;
        exact up to rounding. ``forbidden_offsets(b, a)`` is ``-forbidden_offsets(a,
        b)[::-1, ::-1]``.
    """
    return forbidden_offsets_many([(a, b)], rules)[0]


def leg_hover_window(leg: Trajectory, point: Sequence[float] | np.ndarray,
                     rules: ConflictRules) -> np.ndarray:
    """Times, from the leg's departure, at which the leg is within separation of a point.

    A hover at ``point`` occupied during ``[s, s + L]`` and the leg departing at ``D``
    conflict unless, for every returned ``[u, v]``, ``D + v <= s`` or ``D + u >= s + L``.

    Parameters
    ----------
    leg
        The leg; its departure is ``leg.start_s``.
    point
        The hover point ``[x, y, z]`` (m).
    rules
        Separation rules.

    Returns
    -------
    numpy.ndarray
        ``(k, 2)`` sorted disjoint closed intervals of times relative to the departure
        (s), read-only; tangential contact included.
    """
    check_rules(rules)
    target = check_point(point, "point")
    table = SegmentTable.from_trajectory(leg)
    t0, duration = table.packed[:, 0], table.packed[:, 1]
    start, velocity = table.packed[:, 2:5], table.packed[:, 5:8]
    p = start - target
    q = velocity * duration[:, None]
    ring = slice(0, 2) if rules.shape == "cylinder" else slice(0, 3)
    lo, hi = quadric_range(p[:, ring], q[:, ring], rules.separation_m ** 2)
    lo, hi = np.maximum(lo, 0.0), np.minimum(hi, 1.0)
    if rules.shape == "cylinder":
        z_lo, z_hi = slab_range(p[:, 2], q[:, 2], rules.vertical_separation_m)
        lo, hi = np.maximum(lo, z_lo), np.minimum(hi, z_hi)
    found = lo <= hi
    base = t0[found] - leg.start_s
    return union_of_intervals(np.column_stack((base + lo[found] * duration[found],
                                               base + hi[found] * duration[found])))


def points_conflict(p: np.ndarray, q: np.ndarray, rules: ConflictRules) -> bool:
    """Whether two points are within the separation (tangential contact included)."""
    return bool(within(p - q, rules))


def points_conflict_matrix(points: np.ndarray, rules: ConflictRules) -> np.ndarray:
    """``(n, n)`` bool: which pairs of ``points`` are within the separation.

    The vectorised :func:`points_conflict` (tangential contact included).
    """
    check_rules(rules)
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    return within(pts[:, None, :] - pts[None, :, :], rules)


def hovers_conflict(p: Sequence[float] | np.ndarray, q: Sequence[float] | np.ndarray,
                    rules: ConflictRules) -> bool:
    """Whether hovers at points ``p`` and ``q`` must not overlap in time.

    True when the points are within the separation (tangential contact included); the
    paper's rule (a), two drones on the same task point, is the case ``p == q``.
    """
    check_rules(rules)
    return points_conflict(check_point(p, "p"), check_point(q, "q"), rules)


#: Two station points closer than this (m) are the same station.
SAME_STATION_M = 1e-6


def station_occupancy_conflict(p: Sequence[float] | np.ndarray,
                               q: Sequence[float] | np.ndarray) -> bool:
    """Whether drones on stations at ``p`` and ``q`` must not be there at the same time.

    One drone on a station at a time: this is :func:`hovers_conflict` with the separation
    taken as any positive value smaller than the distance between distinct stations, so
    it is true exactly when ``p`` and ``q`` are the same station point (within
    :data:`SAME_STATION_M`). Drones parked on distinct stations are on the ground and
    never conflict, even when the stations are closer than ``separation_m``.
    """
    delta = check_point(p, "p") - check_point(q, "q")
    return float(np.linalg.norm(delta)) <= SAME_STATION_M
