"""Or-opt: a segment of 1-3 consecutive tasks moves to another place of the same or
another route, optionally reversed.

The places tried for a segment (granular): after or before one of its first task's
neighbours, and first in the routes of its nearest stations (every route when the
stations' lists hold them all). A move may empty its route or give an idle drone its
first tasks (:class:`~.state.FleetRules`), each flying drone costing
``pricing.per_drone``.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

from mctp.solvers.upper.local_search.marks import OR_OPT, stamp, stamp_all, tested, unchanged
from mctp.solvers.upper.local_search.state import (
    BACK_DIST,
    BACK_TIME,
    DIST,
    FWD_DIST,
    FWD_TIME,
    RAW_DIST,
    RAW_TIME,
    TIME,
    acceptable,
    better,
    gain,
    locate,
    longest_other,
    move_segment,
    top3,
    update_route,
)

#: What taking the segment at positions ``i..i+length-1`` out of its route changes:
#: ``last`` its last task; ``rem_d``/``rem_t`` the legs to and from it replaced by one
#: leg; ``in_*`` the legs inside it, forward and backward; ``work`` its tasks' work;
#: ``out_*`` the route's change without it (``t1_out`` its new time) and ``empty_*`` the
#: same when the segment is the whole route (the route then no longer flies).
SegmentOut = namedtuple("SegmentOut", [
    "length", "last", "rem_d", "rem_t", "in_fd", "in_bd", "in_ft", "in_bt", "work",
    "t1_out", "out_d", "out_t", "empty_t1", "empty_d", "empty_t"])

#: Columns of the per-place values shared by every segment length: the longest other
#: route, the route's raw minus effective distance and time (an idle route's raw totals
#: are its start -> end leg, its effective ones 0), the place's leg (distance, time), the
#: legs from the place's first node to the segment's first task and from that task to the
#: place's second node.
(OMAX, BASE_D, BASE_T, LEG_D, LEG_T, TO_FIRST_D, TO_FIRST_T, FROM_FIRST_D,
 FROM_FIRST_T) = range(9)


@njit(cache=True, inline="always")
def _candidate_places(m, near, scratch, first):
    """The places (route, position after which to insert) tried for a segment starting
    with task terminal ``first``, into the scratch's ``place_route``/``place_pos``; their
    count."""
    stations, tasks = near.stations, near.tasks
    CR, CP = scratch.place_route, scratch.place_pos
    route_of, position = scratch.route_of, scratch.position
    n = route_of.shape[0]
    nc = 0
    if stations.shape[1] >= m:
        for d in range(m):
            CR[nc] = d
            CP[nc] = 0
            nc += 1
    else:
        for t in range(stations.shape[1]):
            CR[nc] = stations[first - m, t]
            CP[nc] = 0
            nc += 1
    for t in range(tasks.shape[1]):
        u = tasks[first - m, t]
        if u < 0 or u >= n:
            continue
        ru = route_of[u]
        CR[nc] = ru
        CP[nc] = position[u]
        nc += 1
        if position[u] > 1:
            CR[nc] = ru
            CP[nc] = position[u] - 1
            nc += 1
    return nc


@njit(cache=True, inline="always")
def _all_unchanged(marks, m, first, r1, place_route, nc, longest):
    """Whether the marks let the segment start ``first`` of ``r1`` be skipped: its route
    and the places' routes unchanged since it was last tested, none the longest."""
    if r1 == longest or not unchanged(marks, m, OR_OPT, first, r1):
        return False
    for c in range(nc):
        if place_route[c] == longest or not unchanged(marks, m, OR_OPT, first, place_route[c]):
            return False
    return True


@njit(cache=True, inline="always")
def _place_values(state, legs, scratch, shared, nc, r1, first, tv, tix):
    """Fill ``shared`` (columns :data:`OMAX` ...) for each of the ``nc`` places: what
    the moves to a place share whatever the segment's length, read once (the segment's
    route, first task and the longest routes are scalars and arrays of their own)."""
    R, TOT = state.stops, state.totals
    dist, time = legs.dist, legs.time
    for c in range(nc):
        r2 = scratch.place_route[c]
        u = R[r2, scratch.place_pos[c]]
        v = R[r2, scratch.place_pos[c] + 1]
        shared[c, OMAX] = longest_other(tv, tix, r1, r2)
        shared[c, BASE_D] = TOT[RAW_DIST, r2] - TOT[DIST, r2]
        shared[c, BASE_T] = TOT[RAW_TIME, r2] - TOT[TIME, r2]
        shared[c, LEG_D] = dist[u, v]
        shared[c, LEG_T] = time[u, v]
        shared[c, TO_FIRST_D] = dist[u, first]
        shared[c, TO_FIRST_T] = time[u, first]
        shared[c, FROM_FIRST_D] = dist[first, v]
        shared[c, FROM_FIRST_T] = time[first, v]


@njit(cache=True, inline="always")
def _segment_out(state, legs, r1, i, length):
    """:class:`SegmentOut` of the segment at positions ``i..i+length-1`` of ``r1``."""
    R, PF, WK, TOT = state.stops, state.prefix, state.work_to, state.totals
    dist, time = legs.dist, legs.time
    L = length
    s0 = R[r1, i]
    prev = R[r1, i - 1]
    sl = R[r1, i + L - 1]
    nxt = R[r1, i + L]
    rem_d = dist[prev, nxt] - dist[prev, s0] - dist[sl, nxt]
    rem_t = time[prev, nxt] - time[prev, s0] - time[sl, nxt]
    in_fd = PF[FWD_DIST, r1, i + L - 1] - PF[FWD_DIST, r1, i]
    in_bd = PF[BACK_DIST, r1, i + L - 1] - PF[BACK_DIST, r1, i]
    in_ft = PF[FWD_TIME, r1, i + L - 1] - PF[FWD_TIME, r1, i]
    in_bt = PF[BACK_TIME, r1, i + L - 1] - PF[BACK_TIME, r1, i]
    w = WK[r1, i + L - 1] - WK[r1, i - 1]
    t1_out = TOT[TIME, r1] + rem_t - in_ft - w
    out_d = rem_d - in_fd
    out_t = rem_t - in_ft
    e_t1_out, e_out_d, e_out_t = 0.0, 0.0, 0.0
    if state.n_tasks[r1] == L:  # r1 empties (when the segment leaves it)
        e_t1_out = 0.0
        e_out_d = -TOT[DIST, r1]
        e_out_t = -TOT[TIME, r1] + w
    return SegmentOut(L, sl, rem_d, rem_t, in_fd, in_bd, in_ft, in_bt, w, t1_out, out_d,
                      out_t, e_t1_out, e_out_d, e_out_t)


@njit(cache=True, inline="always")
def _fleet_change(n_tasks, rules, fly, r1, r2, length):
    """Whether moving a segment of ``length`` tasks from ``r1`` to ``r2`` keeps the fleet
    rules, and the change of the number of drones flying (r1 emptied -1, r2 opened +1)."""
    dk = np.int64(0)
    if r2 != r1:
        if n_tasks[r1] == length:
            if not rules.fleet_moves:
                return False, dk
            dk -= 1
        if n_tasks[r2] == 0:
            if not (rules.fleet_moves or rules.allow_new):
                return False, dk
            dk += 1
        if fly + dk < rules.lo or fly + dk > rules.hi:
            return False, dk
    return True, dk


@njit(cache=True, inline="always")
def _best_move(state, legs, pricing, rules, scratch, shared, nc, r1, i, fly, curmax):
    """The best improving Or-opt move of the segments starting at position ``i`` of
    ``r1``: its length, target route, position and reversal (length -1: none).

    Eleven parameters: the search's named tuples, the places found for ``i`` and the
    state of the pass. Each place is priced inline (a call per place, with the state's
    arrays as arguments, costs more than the pricing itself).
    """
    R, K, TOT = state.stops, state.n_tasks, state.totals
    dist, time, tol = legs.dist, legs.time, pricing.tol
    CR, CP = scratch.place_route, scratch.place_pos
    best_dp, best_ds = 0.0, 0.0
    best_len, best_r2, best_p, best_rev = np.int64(-1), np.int64(-1), np.int64(-1), np.int64(0)
    for L in range(1, 4):
        if i + L - 1 > K[r1]:
            break
        seg = _segment_out(state, legs, r1, i, L)
        sl = seg.last
        for c in range(nc):
            r2 = CR[c]
            p = CP[c]
            if r2 == r1 and i - 1 <= p <= i + L - 1:
                continue
            ok, dk = _fleet_change(K, rules, fly, r1, r2, L)
            if not ok:
                continue
            o_d, o_t, o_t1 = seg.out_d, seg.out_t, seg.t1_out
            if r2 != r1 and K[r1] == L:  # r1 empties: it no longer flies
                o_d, o_t, o_t1 = seg.empty_d, seg.empty_t, seg.empty_t1
            omax = shared[c, OMAX]
            t2_in = TOT[RAW_TIME, r2] + seg.work
            u = R[r2, p]
            v = R[r2, p + 1]
            for rev in range(2):
                if rev == 1 and L == 1:
                    break
                if rev == 0:
                    e_d = shared[c, TO_FIRST_D] + dist[sl, v] - shared[c, LEG_D]
                    e_t = shared[c, TO_FIRST_T] + time[sl, v] - shared[c, LEG_T]
                    sd, st = seg.in_fd, seg.in_ft
                else:
                    e_d = dist[u, sl] + shared[c, FROM_FIRST_D] - shared[c, LEG_D]
                    e_t = time[u, sl] + shared[c, FROM_FIRST_T] - shared[c, LEG_T]
                    sd, st = seg.in_bd, seg.in_bt
                if r2 == r1:
                    dd = seg.rem_d + e_d + sd - seg.in_fd
                    dt = seg.rem_t + e_t + st - seg.in_ft
                    t1 = TOT[TIME, r1] + dt
                    dp, ds = gain(pricing, dd, dt, t1, t1, omax, curmax)
                else:
                    dd = o_d + shared[c, BASE_D] + e_d + sd
                    dt = o_t + shared[c, BASE_T] + e_t + st
                    dp, ds = gain(pricing, dd, dt, o_t1, t2_in + e_t + st, omax, curmax)
                    dp += pricing.per_drone * dk
                    ds += pricing.per_drone * dk
                if acceptable(dp, ds, tol) and better(dp, ds, best_dp, best_ds, tol):
                    best_dp, best_ds = dp, ds
                    best_len, best_r2, best_p, best_rev = L, r2, p, rev
    return best_len, best_r2, best_p, best_rev


@njit(cache=True)
def _apply(state, legs, scratch, marks, r1, i, length, r2, p, rev):
    """Make the move (the segment at ``i`` of ``length`` tasks of ``r1`` after position
    ``p`` of ``r2``, reversed when ``rev``, as :func:`_best_move` returns it); return the
    change of the number of drones flying."""
    K = state.n_tasks
    dfly = 0
    if r2 != r1:
        dfly = (1 if K[r2] == 0 else 0) - (1 if K[r1] == length else 0)
        if dfly != 0:
            stamp_all(marks)
    stamp(marks, r1)
    stamp(marks, r2)
    move_segment(state.stops, K, r1, i, length, r2, p, rev == 1, scratch.buf1)
    update_route(state, legs, r1)
    locate(state.stops, K, r1, scratch.route_of, scratch.position)
    if r2 != r1:
        update_route(state, legs, r2)
        locate(state.stops, K, r2, scratch.route_of, scratch.position)
    return dfly


@njit(cache=True)
def or_opt_pass(state, legs, pricing, rules, near, scratch, marks, budget):
    """Or-opt of segments of 1-3 tasks, best move per segment start; the moves applied.

    ``near``: the granular neighbour tasks and stations (:class:`~.neighbours.Neighbours`);
    ``rules``: which fleet changes are allowed.
    """
    R, K, TOT = state.stops, state.n_tasks, state.totals
    m = legs.m
    moves = 0
    fly = np.int64(0)
    for d in range(m):
        if K[d] > 0:
            fly += 1
        locate(R, K, d, scratch.route_of, scratch.position)
    shared = np.empty((scratch.place_route.shape[0], 9))
    tv, tix = top3(TOT, m)  # kept current: recomputed after each move only
    for r1 in range(m):
        i = np.int64(1)
        while i <= K[r1] and moves < budget:
            curmax = max(tv[0], 0.0)
            first = R[r1, i]
            nc = _candidate_places(m, near, scratch, first)
            if _all_unchanged(marks, m, first, r1, scratch.place_route, nc, tix[0]):
                i += 1
                continue
            _place_values(state, legs, scratch, shared, nc, r1, first, tv, tix)
            best_len, best_r2, best_p, best_rev = _best_move(
                state, legs, pricing, rules, scratch, shared, nc, r1, i, fly, curmax)
            if best_len < 0:
                tested(marks, m, OR_OPT, first)
                i += 1
                continue
            fly += _apply(state, legs, scratch, marks, r1, i, best_len, best_r2, best_p, best_rev)
            tv, tix = top3(TOT, m)
            moves += 1
    return moves
