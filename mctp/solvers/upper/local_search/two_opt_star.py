"""2-opt* between two routes: cut both and reconnect them, in either variant.

Variant 0 exchanges the tails; variant 1 joins the first route's head with the second's
reversed head, and the first's reversed tail with the second's tail
(:func:`apply_star`). :func:`two_opt_star_pass` prices every pair of cuts (O(n^2), for
small instances and when idle drones may get tasks); :func:`two_opt_star_granular` only
the cuts that create an edge to a granular neighbour (as PyVRP and HGS do, O(n |near|)).
The two price the same moves with sums taken in a different order, so each keeps its own.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mctp.solvers.upper.local_search.marks import TWO_OPT_STAR, stamp, tested, unchanged
from mctp.solvers.upper.local_search.state import (
    BACK_DIST,
    BACK_TIME,
    DIST,
    FWD_DIST,
    FWD_TIME,
    TIME,
    acceptable,
    better,
    gain,
    locate,
    locate_all,
    longest_other,
    top3,
    update_route,
)


@njit(cache=True)
def apply_star(state, r1, i, r2, j, variant, scratch):
    """Rebuild routes r1 and r2 after a 2-opt* move cutting r1 after i and r2 after j.

    variant 0: r1 head (0..i) + r2 tail (j+1..K2) + end1; r2 head (0..j) + r1 tail + end2.
    variant 1: r1 head + reversed r2 tasks 1..j + end1; start2 + reversed r1 tasks
    i+1..K1 + r2 tail (j+1..K2) + end2.
    """
    R, K = state.stops, state.n_tasks
    buf1, buf2 = scratch.buf1, scratch.buf2
    k1 = K[r1]
    k2 = K[r2]
    end1 = R[r1, k1 + 1]
    end2 = R[r2, k2 + 1]
    n1 = 0
    n2 = 0
    if variant == 0:
        for t in range(j + 1, k2 + 1):
            buf1[n1] = R[r2, t]
            n1 += 1
        for t in range(i + 1, k1 + 1):
            buf2[n2] = R[r1, t]
            n2 += 1
        first2 = j + 1
    else:
        for t in range(j, 0, -1):
            buf1[n1] = R[r2, t]
            n1 += 1
        for t in range(k1, i, -1):
            buf2[n2] = R[r1, t]
            n2 += 1
        for t in range(j + 1, k2 + 1):
            buf2[n2] = R[r2, t]
            n2 += 1
        first2 = 1
    _write_tasks(R, K, r1, i + 1, buf1, n1, end1)
    _write_tasks(R, K, r2, first2, buf2, n2, end2)


@njit(cache=True, inline="always")
def _write_tasks(R, K, r, first, buf, n, end):
    """Route ``r`` from position ``first`` on: the ``n`` tasks of ``buf``, then ``end``."""
    for t in range(n):
        R[r, first + t] = buf[t]
    R[r, first + n] = end
    K[r] = first - 1 + n


@njit(cache=True)
def _apply(state, legs, scratch, marks, r1, i, r2, j, variant):
    """Make the move (cut ``r1`` after ``i`` and ``r2`` after ``j``, ``variant`` as in
    :func:`apply_star`) and update both routes' sums and marks."""
    apply_star(state, r1, i, r2, j, variant, scratch)
    update_route(state, legs, r1)
    update_route(state, legs, r2)
    stamp(marks, r1)
    stamp(marks, r2)


# ------------------------------------------------------------------------ every cut pair


@njit(cache=True, inline="always")
def _tail_of_first(state, legs, r1, i, r2):
    """r1's tail after position ``i`` put into r2: forward after r2's head (its distance
    and time ``x0``, entered at ``tgt0``) or reversed before r2's tail (``y1``, left from
    ``src1``)."""
    R, K, PF, WK = state.stops, state.n_tasks, state.prefix, state.work_to
    dist, time = legs.dist, legs.time
    k1 = K[r1]
    k2 = K[r2]
    start2 = R[r2, 0]
    end2 = R[r2, k2 + 1]
    w_tail1 = WK[r1, k1] - WK[r1, i]
    if i < k1:
        b1 = R[r1, i + 1]
        z1 = R[r1, k1]
        x0_d = PF[FWD_DIST, r1, k1] - PF[FWD_DIST, r1, i + 1] + dist[z1, end2]
        x0_t = PF[FWD_TIME, r1, k1] - PF[FWD_TIME, r1, i + 1] + time[z1, end2] + w_tail1
        y1_d = dist[start2, z1] + PF[BACK_DIST, r1, k1] - PF[BACK_DIST, r1, i + 1]
        y1_t = time[start2, z1] + PF[BACK_TIME, r1, k1] - PF[BACK_TIME, r1, i + 1] + w_tail1
        return x0_d, x0_t, y1_d, y1_t, b1, b1
    return 0.0, 0.0, 0.0, 0.0, end2, start2


@njit(cache=True, inline="always")
def _best_cut_in(state, legs, pricing, r1, i, r2, tail, omax, curmax, best):
    """``best`` (objective and tie-break change, route, cut, variant) updated with the
    cuts of ``r2`` against r1's cut after ``i``; ``tail`` from :func:`_tail_of_first`,
    ``omax``/``curmax`` the longest other route and the longest now."""
    R, K, PF, WK, TOT = state.stops, state.n_tasks, state.prefix, state.work_to, state.totals
    dist, time, tol = legs.dist, legs.time, pricing.tol
    best_dp, best_ds, best_r2, best_j, best_variant = best
    x0_d, x0_t, y1_d, y1_t, tgt0, src1 = tail
    k1 = K[r1]
    k2 = K[r2]
    a1 = R[r1, i]
    end1 = R[r1, k1 + 1]
    hd_d = PF[FWD_DIST, r1, i]
    hd_t = PF[FWD_TIME, r1, i] + WK[r1, i]
    base_d = TOT[DIST, r1] + TOT[DIST, r2]
    base_t = TOT[TIME, r1] + TOT[TIME, r2]
    sym = r2 > r1 or k2 == 0  # variant 0 is symmetric in (r1, i), (r2, j)
    for j in range(k2 + 1):
        c2 = R[r2, j]
        nx2 = R[r2, j + 1]
        if sym and not (i == k1 and j == k2) and i + k2 - j > 0 and j + k1 - i > 0:
            if j < k2:
                z2 = R[r2, k2]
                d1 = hd_d + dist[a1, nx2] + PF[FWD_DIST, r2, k2] - PF[FWD_DIST, r2, j + 1] \
                    + dist[z2, end1]
                t1 = hd_t + time[a1, nx2] + PF[FWD_TIME, r2, k2] - PF[FWD_TIME, r2, j + 1] \
                    + time[z2, end1] + WK[r2, k2] - WK[r2, j]
            else:
                d1 = hd_d + dist[a1, end1]
                t1 = hd_t + time[a1, end1]
            d2 = PF[FWD_DIST, r2, j] + dist[c2, tgt0] + x0_d
            t2 = PF[FWD_TIME, r2, j] + WK[r2, j] + time[c2, tgt0] + x0_t
            dp, ds = gain(pricing, d1 + d2 - base_d, t1 + t2 - base_t, t1, t2, omax, curmax)
            if acceptable(dp, ds, tol) and better(dp, ds, best_dp, best_ds, tol):
                best_dp, best_ds, best_r2, best_j, best_variant = dp, ds, r2, j, np.int64(0)
        if not (i == k1 and j == 0) and i + j > 0 and k1 - i + k2 - j > 0:
            if j >= 1:
                f2 = R[r2, 1]
                d1 = hd_d + dist[a1, c2] + PF[BACK_DIST, r2, j] - PF[BACK_DIST, r2, 1] \
                    + dist[f2, end1]
                t1 = hd_t + time[a1, c2] + PF[BACK_TIME, r2, j] - PF[BACK_TIME, r2, 1] \
                    + time[f2, end1] + WK[r2, j]
            else:
                d1 = hd_d + dist[a1, end1]
                t1 = hd_t + time[a1, end1]
            d2 = y1_d + dist[src1, nx2] + PF[FWD_DIST, r2, k2 + 1] - PF[FWD_DIST, r2, j + 1]
            t2 = y1_t + time[src1, nx2] + PF[FWD_TIME, r2, k2 + 1] - PF[FWD_TIME, r2, j + 1] \
                + WK[r2, k2] - WK[r2, j]
            dp, ds = gain(pricing, d1 + d2 - base_d, t1 + t2 - base_t, t1, t2, omax, curmax)
            if acceptable(dp, ds, tol) and better(dp, ds, best_dp, best_ds, tol):
                best_dp, best_ds, best_r2, best_j, best_variant = dp, ds, r2, j, np.int64(1)
    return best_dp, best_ds, best_r2, best_j, best_variant


@njit(cache=True)
def two_opt_star_pass(state, legs, pricing, budget, allow_new, scratch, marks):
    """2-opt* between routes, for each cut of the first route the best cut of another;
    idle routes take part when ``allow_new``. Returns the moves applied."""
    K, TOT = state.n_tasks, state.totals
    m = legs.m
    moves = 0
    tv, tix = top3(TOT, m)  # kept current: recomputed after each move only
    for r1 in range(m):
        if K[r1] == 0:
            continue
        i = np.int64(0)
        while i <= K[r1] and moves < budget:
            curmax = max(tv[0], 0.0)
            best = (0.0, 0.0, np.int64(-1), np.int64(-1), np.int64(-1))
            for r2 in range(m):
                if r2 == r1 or (K[r2] == 0 and not allow_new):
                    continue
                omax = longest_other(tv, tix, r1, r2)
                best = _best_cut_in(state, legs, pricing, r1, i, r2,
                                    _tail_of_first(state, legs, r1, i, r2), omax, curmax, best)
            _, _, best_r2, best_j, best_variant = best
            if best_r2 < 0:
                i += 1
                continue
            _apply(state, legs, scratch, marks, r1, i, best_r2, best_j, best_variant)
            tv, tix = top3(TOT, m)
            moves += 1
    return moves


# ---------------------------------------------------------------------- granular cuts


@njit(cache=True, inline="always")
def _star_anchor(state, legs, r1, i):
    """What every 2-opt* move cutting r1 after i reads of r1 (:func:`_star_gain`): its
    nodes ``(k1, a1, end1, b1, z1)`` and sums ``(hd_d, hd_t, w_tail1, d1, t1, prefix[0..3,
    r1, k1] and prefix[0..3, r1, i + 1] interleaved, totals[DIST, r1], totals[TIME,
    r1])``, ``d1``/``t1`` r1's distance/time when it keeps its head alone."""
    R, K, PF, WK, TOT = state.stops, state.n_tasks, state.prefix, state.work_to, state.totals
    dist, time = legs.dist, legs.time
    k1 = K[r1]
    a1 = R[r1, i]
    end1 = R[r1, k1 + 1]
    hd_d = PF[FWD_DIST, r1, i]
    hd_t = PF[FWD_TIME, r1, i] + WK[r1, i]
    nodes = (k1, a1, end1, R[r1, i + 1], R[r1, k1])
    sums = (hd_d, hd_t, WK[r1, k1] - WK[r1, i], hd_d + dist[a1, end1], hd_t + time[a1, end1],
            PF[0, r1, k1], PF[0, r1, i + 1], PF[1, r1, k1], PF[1, r1, i + 1],
            PF[2, r1, k1], PF[2, r1, i + 1], PF[3, r1, k1], PF[3, r1, i + 1],
            TOT[DIST, r1], TOT[TIME, r1])
    return nodes, sums


@njit(cache=True, inline="always")
def _star_gain(state, legs, pricing, nodes, sums, i, r2, j, variant, omax, curmax):
    """(objective, tie-break) change of the 2-opt* move cutting r1 after i and r2 after j
    (:func:`apply_star`), both routes flying, r1 read once per cut (:func:`_star_anchor`);
    inlined in its loop, so its scalars are arguments rather than a tuple."""
    R, K, PF, WK, TOT = state.stops, state.n_tasks, state.prefix, state.work_to, state.totals
    dist, time = legs.dist, legs.time
    k1, a1, end1, b1, z1 = nodes
    hd_d, hd_t, w_tail1, d1_head, t1_head = sums[0], sums[1], sums[2], sums[3], sums[4]
    k2 = K[r2]
    start2 = R[r2, 0]
    end2 = R[r2, k2 + 1]
    c2 = R[r2, j]
    nx2 = R[r2, j + 1]
    if variant == 0:
        if j < k2:
            z2 = R[r2, k2]
            d1 = hd_d + dist[a1, nx2] + PF[0, r2, k2] - PF[0, r2, j + 1] + dist[z2, end1]
            t1 = hd_t + time[a1, nx2] + PF[2, r2, k2] - PF[2, r2, j + 1] \
                + time[z2, end1] + WK[r2, k2] - WK[r2, j]
        else:
            d1 = d1_head
            t1 = t1_head
        if i < k1:
            d2 = PF[0, r2, j] + dist[c2, b1] + sums[5] - sums[6] + dist[z1, end2]
            t2 = PF[2, r2, j] + WK[r2, j] + time[c2, b1] + sums[9] - sums[10] \
                + time[z1, end2] + w_tail1
        else:
            d2 = PF[0, r2, j] + dist[c2, end2]
            t2 = PF[2, r2, j] + WK[r2, j] + time[c2, end2]
    else:
        if j >= 1:
            f2 = R[r2, 1]
            d1 = hd_d + dist[a1, c2] + PF[1, r2, j] - PF[1, r2, 1] + dist[f2, end1]
            t1 = hd_t + time[a1, c2] + PF[3, r2, j] - PF[3, r2, 1] + time[f2, end1] \
                + WK[r2, j]
        else:
            d1 = d1_head
            t1 = t1_head
        if i < k1:
            d2 = dist[start2, z1] + sums[7] - sums[8] + dist[b1, nx2]
            t2 = time[start2, z1] + sums[11] - sums[12] + w_tail1 + time[b1, nx2]
        else:
            d2 = dist[start2, nx2]
            t2 = time[start2, nx2]
        d2 += PF[0, r2, k2 + 1] - PF[0, r2, j + 1]
        t2 += PF[2, r2, k2 + 1] - PF[2, r2, j + 1] + WK[r2, k2] - WK[r2, j]
    return gain(pricing, d1 + d2 - sums[13] - TOT[DIST, r2],
                t1 + t2 - sums[14] - TOT[TIME, r2], t1, t2, omax, curmax)


@njit(cache=True, inline="always")
def _star_valid(k1, i, k2, j, variant):
    """Whether the 2-opt* move leaves both routes with a task and changes them."""
    if j < 0 or j > k2:
        return False
    if variant == 0:
        return not (i == k1 and j == k2) and i + k2 - j > 0 and j + k1 - i > 0
    return not (i == k1 and j == 0) and i + j > 0 and k1 - i + k2 - j > 0


@njit(cache=True, inline="always")
def _all_unchanged(state, m, near, scratch, marks, r1, i, longest):
    """Whether the marks let r1's cut after ``i`` be skipped: its route and the routes of
    the cut's nodes' neighbours unchanged since it was last tested, none the longest."""
    R, k1 = state.stops, state.n_tasks[r1]
    route_of = scratch.route_of
    n = route_of.shape[0]
    a1 = R[r1, i]
    if r1 == longest or not unchanged(marks, m, TWO_OPT_STAR, a1, r1):
        return False
    for side in range(2):
        x = R[r1, i + side]
        if x < m or (side == 1 and i == k1):
            continue
        for t in range(near.shape[1]):
            v = near[x - m, t]
            if m <= v < n and (route_of[v] == longest
                               or not unchanged(marks, m, TWO_OPT_STAR, a1, route_of[v])):
                return False
    return True


@njit(cache=True, inline="always")
def _best_granular_cut(state, legs, pricing, near, scratch, r1, i, tv, tix):
    """The best improving granular 2-opt* move cutting r1 after ``i``: the other route,
    its cut and the variant (route -1: none)."""
    K = state.n_tasks
    m, tol = legs.m, pricing.tol
    route_of, position = scratch.route_of, scratch.position
    n = route_of.shape[0]
    k1 = K[r1]
    curmax = max(tv[0], 0.0)
    best_dp, best_ds = 0.0, 0.0
    best_r2, best_j, best_variant = np.int64(-1), np.int64(-1), np.int64(-1)
    nodes, sums = _star_anchor(state, legs, r1, i)
    for side in range(2):
        # side 0: new edges from a = stops[r1, i]; side 1: from b = stops[r1, i + 1]
        x = state.stops[r1, i + side]
        if x < m or (side == 1 and i == k1):
            continue
        for t in range(near.shape[1]):
            v = near[x - m, t]
            if v < m or v >= n:
                continue
            r2 = route_of[v]
            if r2 == r1 or K[r2] == 0:
                continue
            omax = longest_other(tv, tix, r1, r2)
            for variant in range(2):
                # the cut of r2 that makes the edge x - v
                j = position[v] - 1 if (variant == 0) == (side == 0) else position[v]
                if not _star_valid(k1, i, K[r2], j, variant):
                    continue
                dp, ds = _star_gain(state, legs, pricing, nodes, sums, i, r2, j, variant,
                                    omax, curmax)
                if acceptable(dp, ds, tol) and better(dp, ds, best_dp, best_ds, tol):
                    best_dp, best_ds = dp, ds
                    best_r2, best_j, best_variant = r2, j, np.int64(variant)
    return best_r2, best_j, best_variant


@njit(cache=True)
def two_opt_star_granular(state, legs, pricing, budget, near, scratch, marks):
    """2-opt* between flying routes on granular neighbourhoods: for each cut of the first
    route (after ``a``, before ``b``) only the cuts of another route that create an edge
    from ``a`` or ``b`` to one of its neighbours ``near`` are priced. Returns the moves
    applied."""
    K, TOT = state.n_tasks, state.totals
    m = legs.m
    moves = 0
    locate_all(state, m, scratch.route_of, scratch.position)
    tv, tix = top3(TOT, m)  # kept current: recomputed after each move only
    for r1 in range(m):
        i = np.int64(0)
        while i <= K[r1] and moves < budget:
            if K[r1] == 0:
                break
            if _all_unchanged(state, m, near, scratch, marks, r1, i, tix[0]):
                i += 1
                continue
            best_r2, best_j, best_variant = _best_granular_cut(state, legs, pricing, near,
                                                               scratch, r1, i, tv, tix)
            if best_r2 < 0:
                tested(marks, m, TWO_OPT_STAR, state.stops[r1, i])
                i += 1
                continue
            _apply(state, legs, scratch, marks, r1, i, best_r2, best_j, best_variant)
            locate(state.stops, K, r1, scratch.route_of, scratch.position)
            locate(state.stops, K, best_r2, scratch.route_of, scratch.position)
            tv, tix = top3(TOT, m)
            moves += 1
    return moves
