"""The local search's route state, the problem's read-only arrays and the move pricing.

Drone ``d``'s route is held in a :class:`RouteState` as

    ``stops[d, 0] = d``, ``stops[d, 1..n_tasks[d]]`` its task terminals,
    ``stops[d, n_tasks[d] + 1]`` its end station,

with, per route and position ``p``, the prefix sums ``prefix[FWD_DIST | BACK_DIST |
FWD_TIME | BACK_TIME, d, p]`` of the legs up to ``p`` (backward: each leg taken the other
way, so that reversing a segment is priced exactly on asymmetric matrices), the work
``work_to[d, p]`` of the tasks at positions ``1..p``, and the route's totals
``totals[RAW_DIST | RAW_TIME | DIST | TIME, d]`` (raw: an empty route counts its start
-> end leg; effective: 0 when empty). A route's entries beyond its length are never
read.

Every move's change of the objective is exact in O(1) from these sums; the max term
comes from the three longest routes (:func:`top3`).
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

#: The routes of a chromosome and their prefix sums (see the module docstring).
RouteState = namedtuple("RouteState", ["stops", "n_tasks", "prefix", "work_to", "totals"])

#: The problem's read-only arrays: ``(m+n, m+n)`` leg ``time`` and ``dist`` (stations
#: ``0..m-1``, task k is terminal ``m+k``), ``(n,)`` ``work`` of each task, ``m`` stations.
Legs = namedtuple("Legs", ["time", "dist", "work", "m"])

#: The objective's weights: of a unit of total distance, of the longest route time and of
#: a flying drone.
Weights = namedtuple("Weights", ["per_distance", "per_time", "per_drone"])

#: What a move is priced with: the weights of a unit of total distance, of the longest
#: route time and of a flying drone, and the tolerance under which a change is no change.
Pricing = namedtuple("Pricing", ["per_distance", "per_time", "per_drone", "tol"])

#: Which moves the search may make: ``lo`` to ``hi`` drones flying; ``allow_new``: idle
#: drones may get tasks (Or-opt, 2-opt* and the perturbations); ``fleet_moves``: Or-opt may
#: empty a route or open an idle drone, priced per drone; ``granular``: 2-opt* on
#: neighbour edges and the don't-look marks (:mod:`.marks`).
FleetRules = namedtuple("FleetRules", ["lo", "hi", "allow_new", "fleet_moves", "granular"])

#: Work arrays of a search (int64): two segment buffers of ``n + 2``, the route and
#: position of each terminal (``m + n``), the candidate places' routes and positions.
Scratch = namedtuple("Scratch", ["buf1", "buf2", "route_of", "position", "place_route",
                                 "place_pos"])

#: Rows of :attr:`RouteState.prefix`.
FWD_DIST, BACK_DIST, FWD_TIME, BACK_TIME = 0, 1, 2, 3
#: Rows of :attr:`RouteState.totals`.
RAW_DIST, RAW_TIME, DIST, TIME = 0, 1, 2, 3

#: "No route" as a typed value (an untyped ``-1`` makes numba compile literal variants).
NO_ROUTE = np.int64(-1)


@njit(cache=True)
def new_state(m, n):
    """An empty route state for ``m`` drones and ``n`` tasks (only the counts and totals
    are zeroed)."""
    return RouteState(np.empty((m, n + 2), dtype=np.int64), np.zeros(m, dtype=np.int64),
                      np.empty((4, m, n + 2)), np.empty((m, n + 2)), np.zeros((4, m)))


@njit(cache=True)
def new_scratch(m, n, places):
    """A :class:`Scratch` for ``m`` drones, ``n`` tasks and ``places`` candidate places."""
    return Scratch(np.empty(n + 2, dtype=np.int64), np.empty(n + 2, dtype=np.int64),
                   np.zeros(m + n, dtype=np.int64), np.zeros(m + n, dtype=np.int64),
                   np.empty(places, dtype=np.int64), np.empty(places, dtype=np.int64))


@njit(cache=True)
def load(order, alloc, m, fixed_end, closed, stops, n_tasks):
    """Routes of a chromosome into ``stops``/``n_tasks``."""
    for d in range(m):
        n_tasks[d] = 0
        stops[d, 0] = d
    for pos in range(order.shape[0]):
        d = alloc[pos]
        n_tasks[d] += 1
        stops[d, n_tasks[d]] = m + order[pos]
    for d in range(m):
        stops[d, n_tasks[d] + 1] = d if closed else fixed_end[d]


@njit(cache=True)
def store(stops, n_tasks, m, order, alloc):
    """Routes back into the chromosome: each drone's tasks in route order."""
    pos = 0
    for d in range(m):
        for p in range(1, n_tasks[d] + 1):
            order[pos] = stops[d, p] - m
            alloc[pos] = d
            pos += 1


@njit(cache=True)
def copy_routes(stops, n_tasks, stops_to, n_tasks_to):
    """Copy the routes ``stops``/``n_tasks`` into ``stops_to``/``n_tasks_to``."""
    for d in range(n_tasks.shape[0]):
        n_tasks_to[d] = n_tasks[d]
        for p in range(n_tasks[d] + 2):
            stops_to[d, p] = stops[d, p]


@njit(cache=True)
def update_route(state, legs, r):
    """Recompute the prefix sums and totals of route ``r``."""
    R, PF, WK, TOT = state.stops, state.prefix, state.work_to, state.totals
    dist, time, work, m = legs.dist, legs.time, legs.work, legs.m
    k = state.n_tasks[r]
    PF[FWD_DIST, r, 0] = 0.0
    PF[BACK_DIST, r, 0] = 0.0
    PF[FWD_TIME, r, 0] = 0.0
    PF[BACK_TIME, r, 0] = 0.0
    WK[r, 0] = 0.0
    for p in range(1, k + 2):
        a = R[r, p - 1]
        b = R[r, p]
        PF[FWD_DIST, r, p] = PF[FWD_DIST, r, p - 1] + dist[a, b]
        PF[BACK_DIST, r, p] = PF[BACK_DIST, r, p - 1] + dist[b, a]
        PF[FWD_TIME, r, p] = PF[FWD_TIME, r, p - 1] + time[a, b]
        PF[BACK_TIME, r, p] = PF[BACK_TIME, r, p - 1] + time[b, a]
        WK[r, p] = WK[r, p - 1] + (work[b - m] if p <= k else 0.0)
    TOT[RAW_DIST, r] = PF[FWD_DIST, r, k + 1]
    TOT[RAW_TIME, r] = PF[FWD_TIME, r, k + 1] + WK[r, k + 1]
    if k > 0:
        TOT[DIST, r] = TOT[RAW_DIST, r]
        TOT[TIME, r] = TOT[RAW_TIME, r]
    else:
        TOT[DIST, r] = 0.0
        TOT[TIME, r] = 0.0


@njit(cache=True)
def update_all(state, legs):
    """Prefix sums and totals of every route."""
    for d in range(legs.m):
        update_route(state, legs, d)


@njit(cache=True)
def objective(totals, m, wd, wt):
    """Local objective of the current routes: ``wd`` per unit of total distance plus
    ``wt`` per unit of the longest route time."""
    s = 0.0
    mx = 0.0
    for d in range(m):
        s += totals[DIST, d]
        if totals[TIME, d] > mx:
            mx = totals[TIME, d]
    return wd * s + wt * mx


@njit(cache=True)
def flying(n_tasks, m):
    """Drones with at least one task."""
    f = np.int64(0)
    for d in range(m):
        if n_tasks[d] > 0:
            f += 1
    return f


@njit(cache=True)
def full_objective(state, m, weights):
    """Local objective plus ``weights.per_drone`` per flying drone."""
    return objective(state.totals, m, weights.per_distance, weights.per_time) + \
        weights.per_drone * flying(state.n_tasks, m)


@njit(cache=True, inline="always")
def gain(pricing, dd, dt, t1, t2, omax, curmax):
    """Change of (objective, tie-break) of a move.

    ``dd``/``dt`` change the sums of route distances/times, ``t1``/``t2`` are the new
    times of the routes it touches, ``omax`` the longest of the others, ``curmax`` the
    longest now. The tie-break is the objective with the max replaced by the sum of
    route times, so that in min-max problems the routes off the critical one improve too.
    """
    wd, wt = pricing.per_distance, pricing.per_time
    mx = omax
    if t1 > mx:
        mx = t1
    if t2 > mx:
        mx = t2
    return wd * dd + wt * (mx - curmax), wd * dd + wt * dt


@njit(cache=True, inline="always")
def better(dp, ds, best_dp, best_ds, tol):
    """Whether (dp, ds) beats the best so far (lexicographic, objective first)."""
    if dp < best_dp - tol:
        return True
    return dp <= best_dp + tol and ds < best_ds - tol


@njit(cache=True, inline="always")
def acceptable(dp, ds, tol):
    """Whether a move improves: the objective drops, or stays and the tie-break drops."""
    return dp < -tol or (dp <= 0.0 and ds < -tol)


@njit(cache=True)
def top3(totals, m):
    """The three longest effective route times and their routes (-1 where none)."""
    v = np.full(3, -1.0)
    ix = np.full(3, -1, dtype=np.int64)
    for d in range(m):
        t = totals[TIME, d]
        if t > v[0]:
            v[2], ix[2] = v[1], ix[1]
            v[1], ix[1] = v[0], ix[0]
            v[0], ix[0] = t, d
        elif t > v[1]:
            v[2], ix[2] = v[1], ix[1]
            v[1], ix[1] = t, d
        elif t > v[2]:
            v[2], ix[2] = t, d
    return v, ix


@njit(cache=True, inline="always")
def longest_other(v, ix, r1, r2):
    """Longest route time among routes other than ``r1`` and ``r2`` from :func:`top3`."""
    for k in range(3):
        if ix[k] != r1 and ix[k] != r2:
            return max(v[k], 0.0)
    return 0.0


@njit(cache=True)
def locate(stops, n_tasks, r, route_of, position):
    """Route and position of every task of route ``r`` into ``route_of``/``position``
    (indexed by terminal)."""
    for p in range(1, n_tasks[r] + 1):
        route_of[stops[r, p]] = r
        position[stops[r, p]] = p


@njit(cache=True)
def locate_all(state, m, route_of, position):
    """:func:`locate` of every route."""
    for d in range(m):
        locate(state.stops, state.n_tasks, d, route_of, position)


@njit(cache=True)
def move_segment(stops, n_tasks, r1, i, length, r2, p, rev, buf):
    """Move the tasks at positions ``i..i+length-1`` of ``r1`` after position ``p`` of
    ``r2`` (``p`` counted before the removal), reversed when ``rev``."""
    R, K, L = stops, n_tasks, length
    for t in range(L):
        buf[t] = R[r1, i + L - 1 - t] if rev else R[r1, i + t]
    k1 = K[r1]
    for t in range(i, k1 + 2 - L):
        R[r1, t] = R[r1, t + L]
    K[r1] = k1 - L
    if r2 == r1 and p >= i + L:
        p -= L
    k2 = K[r2]
    for t in range(k2 + 1, p, -1):
        R[r2, t + L] = R[r2, t]
    for t in range(L):
        R[r2, p + 1 + t] = buf[t]
    K[r2] = k2 + L
