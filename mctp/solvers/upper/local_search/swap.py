"""Swap: exchange two single tasks of different routes, the partner among the task's
granular neighbours."""

from __future__ import annotations

import numpy as np
from numba import njit

from mctp.solvers.upper.local_search.marks import SWAP, stamp, tested, unchanged
from mctp.solvers.upper.local_search.state import (
    TIME,
    acceptable,
    better,
    gain,
    locate_all,
    longest_other,
    top3,
    update_route,
)


@njit(cache=True, inline="always")
def _all_unchanged(marks, m, x, r1, near, route_of, longest):
    """Whether the marks let anchor ``x`` of route ``r1`` be skipped: its route and its
    neighbours' routes unchanged since it was last tested, none of them the longest."""
    n = route_of.shape[0]
    if r1 == longest or not unchanged(marks, m, SWAP, x, r1):
        return False
    for t in range(near.shape[1]):
        y = near[x - m, t]
        if m <= y < n and (route_of[y] == longest
                           or not unchanged(marks, m, SWAP, x, route_of[y])):
            return False
    return True


@njit(cache=True, inline="always")
def _best_partner(state, legs, pricing, near, scratch, r1, i, tv, tix):
    """The best improving swap of the task at position ``i`` of ``r1``: the partner's
    route and position, or -1, -1."""
    R, TOT = state.stops, state.totals
    dist, time, work, m = legs.dist, legs.time, legs.work, legs.m
    route_of, position = scratch.route_of, scratch.position
    n = route_of.shape[0]
    x = R[r1, i]
    p1 = R[r1, i - 1]
    n1 = R[r1, i + 1]
    wx = work[x - m]
    curmax = max(tv[0], 0.0)
    best_dp, best_ds, best_r2, best_j = 0.0, 0.0, np.int64(-1), np.int64(-1)
    for t in range(near.shape[1]):
        y = near[x - m, t]
        if y < 0 or y >= n:
            continue
        r2 = route_of[y]
        if r2 == r1:
            continue
        j = position[y]
        omax = longest_other(tv, tix, r1, r2)
        p2 = R[r2, j - 1]
        n2 = R[r2, j + 1]
        wy = work[y - m]
        dd1 = dist[p1, y] + dist[y, n1] - dist[p1, x] - dist[x, n1]
        dt1 = time[p1, y] + time[y, n1] - time[p1, x] - time[x, n1] + wy - wx
        dd2 = dist[p2, x] + dist[x, n2] - dist[p2, y] - dist[y, n2]
        dt2 = time[p2, x] + time[x, n2] - time[p2, y] - time[y, n2] + wx - wy
        dp, ds = gain(pricing, dd1 + dd2, dt1 + dt2, TOT[TIME, r1] + dt1,
                      TOT[TIME, r2] + dt2, omax, curmax)
        if acceptable(dp, ds, pricing.tol) and better(dp, ds, best_dp, best_ds, pricing.tol):
            best_dp, best_ds, best_r2, best_j = dp, ds, r2, j
    return best_r2, best_j


@njit(cache=True)
def swap_pass(state, legs, pricing, budget, near, scratch, marks):
    """Exchange two single tasks of different routes, best partner per task among the
    task's neighbours ``near`` (granular); returns the moves applied."""
    R, K, TOT = state.stops, state.n_tasks, state.totals
    m = legs.m
    route_of, position = scratch.route_of, scratch.position
    moves = 0
    locate_all(state, m, route_of, position)
    tv, tix = top3(TOT, m)  # kept current: recomputed after each move only
    for r1 in range(m):
        i = np.int64(1)
        while i <= K[r1] and moves < budget:
            x = R[r1, i]
            if _all_unchanged(marks, m, x, r1, near, route_of, tix[0]):
                i += 1
                continue
            best_r2, best_j = _best_partner(state, legs, pricing, near, scratch, r1, i, tv, tix)
            if best_r2 < 0:
                tested(marks, m, SWAP, x)
                i += 1
                continue
            stamp(marks, r1)
            stamp(marks, best_r2)
            R[r1, i] = R[best_r2, best_j]
            R[best_r2, best_j] = x
            update_route(state, legs, r1)
            update_route(state, legs, best_r2)
            route_of[x], position[x] = best_r2, best_j
            route_of[R[r1, i]], position[R[r1, i]] = r1, i
            tv, tix = top3(TOT, m)
            moves += 1
    return moves
