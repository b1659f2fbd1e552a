"""2-opt inside a route: reverse a segment (its inner legs reversed too, priced exactly on
asymmetric matrices through the forward and backward prefix sums)."""

from __future__ import annotations

import numpy as np
from numba import njit

from mctp.solvers.upper.local_search.marks import TWO_OPT, stamp, tested, unchanged
from mctp.solvers.upper.local_search.state import (
    BACK_DIST,
    BACK_TIME,
    FWD_DIST,
    FWD_TIME,
    NO_ROUTE,
    TIME,
    acceptable,
    better,
    gain,
    longest_other,
    top3,
    update_route,
)


@njit(cache=True, inline="always")
def _best_reversal(state, legs, pricing, r, i, omax, curmax):
    """The best improving reversal of ``r``'s positions ``i+1..j``: ``j``, or -1."""
    R, PF, TOT = state.stops, state.prefix, state.totals
    dist, time = legs.dist, legs.time
    k = state.n_tasks[r]
    a = R[r, i]
    b = R[r, i + 1]
    best_dp, best_ds, best_j = 0.0, 0.0, np.int64(-1)
    for j in range(i + 2, k + 1):
        c = R[r, j]
        e = R[r, j + 1]
        dd = (dist[a, c] + dist[b, e] - dist[a, b] - dist[c, e]
              + (PF[BACK_DIST, r, j] - PF[BACK_DIST, r, i + 1])
              - (PF[FWD_DIST, r, j] - PF[FWD_DIST, r, i + 1]))
        dt = (time[a, c] + time[b, e] - time[a, b] - time[c, e]
              + (PF[BACK_TIME, r, j] - PF[BACK_TIME, r, i + 1])
              - (PF[FWD_TIME, r, j] - PF[FWD_TIME, r, i + 1]))
        t1 = TOT[TIME, r] + dt
        dp, ds = gain(pricing, dd, dt, t1, t1, omax, curmax)
        if acceptable(dp, ds, pricing.tol) and better(dp, ds, best_dp, best_ds, pricing.tol):
            best_dp, best_ds, best_j = dp, ds, j
    return best_j


@njit(cache=True)
def two_opt_pass(state, legs, pricing, budget, marks):
    """2-opt inside every route, best reversal per first edge; returns the moves applied."""
    R, K, TOT = state.stops, state.n_tasks, state.totals
    m = legs.m
    moves = 0
    tv, tix = top3(TOT, m)  # kept current: recomputed after each move only
    crit = tix[0] if marks.shape[0] > 0 else NO_ROUTE
    for r in range(m):
        if r != crit and unchanged(marks, m, TWO_OPT, r, r):
            continue
        i = np.int64(0)
        while i < K[r] - 1 and moves < budget:
            omax = longest_other(tv, tix, r, NO_ROUTE)
            curmax = max(omax, TOT[TIME, r])
            best_j = _best_reversal(state, legs, pricing, r, i, omax, curmax)
            if best_j < 0:
                i += 1
                continue
            lo, hi = i + 1, best_j
            while lo < hi:
                tmp = R[r, lo]
                R[r, lo] = R[r, hi]
                R[r, hi] = tmp
                lo += 1
                hi -= 1
            update_route(state, legs, r)
            tv, tix = top3(TOT, m)
            stamp(marks, r)
            moves += 1
        if moves < budget:
            tested(marks, m, TWO_OPT, r)
    return moves
