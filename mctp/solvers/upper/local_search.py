"""Numba local search over the routes a GA chromosome encodes (the GA's memetic step).

A chromosome (:mod:`.decoder`) is ``order`` (a permutation of the tasks ``0..n-1``) and
``alloc`` (the drone, i.e. station index, serving the task at each position); a drone
serves its tasks in sequence order. Here each drone's route is

    start station ``d`` -> its tasks in order -> end station,

the end station being ``d`` itself when ``closed`` and ``fixed_end[d]`` otherwise (kept
fixed). A route's distance is the sum of its legs, its time the sum of its leg times plus
the work of its tasks; a drone without tasks does not fly and counts zero. The local
objective is

    q2/D * (sum of route distances) + q3/T * (max over drones of route time),

endurance and recharge stops being ignored (the decoder inserts those afterwards).

Neighbourhoods, scanned per anchor with best improvement for that anchor:

- 2-opt inside a route (reversing a segment also reverses its inner legs, so asymmetric
  matrices are handled exactly, through forward and backward prefix sums);
- Or-opt: a segment of 1-3 consecutive tasks moves to another place of the same or
  another route, optionally reversed: after or before one of its first task's
  ``NB`` neighbours (granular neighbour lists, :func:`granular_neighbours`; all other
  tasks in the plain entry points), or first in any route;
- swap of two single tasks between two routes, the partner among the task's neighbours;
- 2-opt* between two routes, both variants (exchange the tails; or join head with
  reversed head and reversed tail with tail).

Every move's change of the objective is exact in O(1) (prefix sums; the max term from
the three longest routes, or the longest among the routes the move leaves alone). A
move is taken when it lowers the objective, or leaves it unchanged and lowers the
tie-break (the same sum with the max replaced by the sum of route times), so that in
min-max problems the routes off the critical one keep improving; the objective never
increases. In :func:`improve_routes` and :func:`iterated_local_search` no move empties a
drone, and an idle drone only gets tasks when ``allow_new``, so the number of drones
that fly stays fixed; :func:`fleet_local_search` (the GA's) prices each flying drone
(q1) and lets Or-opt empty a route or open an idle drone within the fleet bounds.

:func:`improve_routes` is the descent, :func:`iterated_local_search` repeats
perturbation (double bridge inside a route, segment relocation between routes) and
descent, and :func:`improve_chromosome` is the GA's entry point: it takes the decoder's
arguments, scores with the decoder before and after (re-running the descent while the
decoder's new end stations keep improving it), and keeps the change only when the
decoded F does not get worse.

Inputs are trusted (this is a hot path): int64 chromosomes with ``alloc`` in
``0..m-1``, float64 ``(m+n, m+n)`` matrices. On eil51 (50 tasks) a descent from a GA
individual takes about 0.2 ms with one drone and 0.6-1 ms with two (min-max), an ILS
round about 0.2 and 0.35 ms; the first call compiles for 10-20 s (then cached on disk).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from mctp.solvers.upper.decoder import decode_one

#: The iterated local search accepts a trial within this fraction above the best so far.
ACCEPT_SLACK = 0.005

#: Above this many tasks the GA's search is granular everywhere: 2-opt* on neighbour
#: edges (:func:`_two_opt_star_granular`) and the don't-look marks; below, the full
#: 2-opt* pass is cheap (O(n^2) cut pairs) and the search at the paper's sizes (8-50
#: tasks) runs as it did before issue 11. (It was 200 until the route-exchange
#: crossover: on rs200 the granular search then gives the same F, mean of 3 seeds
#: 3.986 against 3.995, in 15% less time.)
GRANULAR_TASKS = 100

#: "No route" as a typed value (an untyped ``-1`` makes numba compile literal variants).
_NONE = np.int64(-1)

# ----------------------------------------------------------------------------- route state
#
# R[d, 0] = d, R[d, 1..K[d]] = task terminals, R[d, K[d] + 1] = end station.
# PF[0|1|2|3, d, p]: prefix sums up to position p of forward distance, backward distance
# (each leg taken the other way), forward time, backward time. WK[d, p]: work of the
# tasks at positions 1..p. TOT[0|1, d]: raw distance and time of the route (an empty
# route counts its start -> end leg), TOT[2|3, d]: effective ones (0 when empty).


@njit(cache=True)
def _load(order, alloc, m, fixed_end, closed, R, K):
    """Routes of a chromosome into ``R``/``K``."""
    for d in range(m):
        K[d] = 0
        R[d, 0] = d
    for pos in range(order.shape[0]):
        d = alloc[pos]
        K[d] += 1
        R[d, K[d]] = m + order[pos]
    for d in range(m):
        R[d, K[d] + 1] = d if closed else fixed_end[d]


@njit(cache=True)
def _store(R, K, m, order, alloc):
    """Routes back into the chromosome: each drone's tasks in route order."""
    pos = 0
    for d in range(m):
        for p in range(1, K[d] + 1):
            order[pos] = R[d, p] - m
            alloc[pos] = d
            pos += 1


@njit(cache=True)
def _copy_routes(R, K, R_to, K_to):
    """Copy the routes ``R``/``K`` into ``R_to``/``K_to`` (same shapes)."""
    for d in range(K.shape[0]):
        K_to[d] = K[d]
        for p in range(K[d] + 2):
            R_to[d, p] = R[d, p]


@njit(cache=True)
def _prefix(r, R, K, PF, WK, TOT, dist, time, work, m):
    """Recompute the prefix sums and totals of route ``r``."""
    k = K[r]
    PF[0, r, 0] = 0.0
    PF[1, r, 0] = 0.0
    PF[2, r, 0] = 0.0
    PF[3, r, 0] = 0.0
    WK[r, 0] = 0.0
    for p in range(1, k + 2):
        a = R[r, p - 1]
        b = R[r, p]
        PF[0, r, p] = PF[0, r, p - 1] + dist[a, b]
        PF[1, r, p] = PF[1, r, p - 1] + dist[b, a]
        PF[2, r, p] = PF[2, r, p - 1] + time[a, b]
        PF[3, r, p] = PF[3, r, p - 1] + time[b, a]
        WK[r, p] = WK[r, p - 1] + (work[b - m] if p <= k else 0.0)
    TOT[0, r] = PF[0, r, k + 1]
    TOT[1, r] = PF[2, r, k + 1] + WK[r, k + 1]
    if k > 0:
        TOT[2, r] = TOT[0, r]
        TOT[3, r] = TOT[1, r]
    else:
        TOT[2, r] = 0.0
        TOT[3, r] = 0.0


@njit(cache=True)
def _objective(TOT, m, wd, wt):
    """Local objective of the current routes."""
    s = 0.0
    mx = 0.0
    for d in range(m):
        s += TOT[2, d]
        if TOT[3, d] > mx:
            mx = TOT[3, d]
    return wd * s + wt * mx


@njit(cache=True, inline="always")
def _gain(wd, wt, dd, dt, t1, t2, omax, curmax):
    """Change of (objective, tie-break) of a move.

    ``dd``/``dt`` change the sums of route distances/times, ``t1``/``t2`` are the new
    times of the routes it touches, ``omax`` the longest of the others, ``curmax`` the
    longest now.
    """
    mx = omax
    if t1 > mx:
        mx = t1
    if t2 > mx:
        mx = t2
    return wd * dd + wt * (mx - curmax), wd * dd + wt * dt


@njit(cache=True, inline="always")
def _better(dp, ds, bdp, bds, tol):
    """Whether (dp, ds) beats the best so far (lexicographic, objective first)."""
    if dp < bdp - tol:
        return True
    return dp <= bdp + tol and ds < bds - tol


@njit(cache=True, inline="always")
def _acceptable(dp, ds, tol):
    """Whether a move improves: the objective drops, or stays and the tie-break drops."""
    return dp < -tol or (dp <= 0.0 and ds < -tol)


@njit(cache=True)
def _new_state(m, n):
    """Route state: R, K, PF, WK, TOT (see the comment above); only ``K`` and ``TOT`` are
    zeroed, a route's entries beyond its length are never read."""
    R = np.empty((m, n + 2), dtype=np.int64)
    K = np.zeros(m, dtype=np.int64)
    PF = np.empty((4, m, n + 2))
    WK = np.empty((m, n + 2))
    TOT = np.zeros((4, m))
    return R, K, PF, WK, TOT


@njit(cache=True)
def _refresh(R, K, PF, WK, TOT, dist, time, work, m):
    """Prefix sums and totals of every route."""
    for d in range(m):
        _prefix(d, R, K, PF, WK, TOT, dist, time, work, m)


# ------------------------------------------------------------------ don't-look marks
#
# MK (int64): MK[0] the move clock, MK[1] the clock of the last change that concerns every
# anchor (the number of drones flying changed), MK[2 + r] the clock of route r's last
# change, MK[2 + m + op * T + x] the clock at which operator op last found no move for
# anchor terminal x (T terminals). An anchor whose candidate routes are all unchanged
# since then, none of them the longest route, is skipped (route-level don't-look bits,
# as in HGS; a move's gain depends on other routes only through the makespan, so moves
# touching the longest route are always priced). An empty MK disables the marks.


@njit(cache=True)
def _new_marks(m, terminals):
    """Marks with every anchor untested."""
    MK = np.zeros(2 + m + 4 * terminals, dtype=np.int64)
    MK[2 + m:] = -1
    return MK


@njit(cache=True, inline="always")
def _stamp(MK, r):
    """Route ``r`` changed now."""
    if MK.shape[0] > 0:
        MK[0] += 1
        MK[2 + r] = MK[0]


@njit(cache=True)
def _stamp_all(MK):
    """A change that concerns every anchor (the fleet size changed)."""
    if MK.shape[0] > 0:
        MK[0] += 1
        MK[1] = MK[0]


@njit(cache=True, inline="always")
def _unchanged(MK, m, op, x, r):
    """Whether route ``r`` is unchanged since operator ``op`` last tested anchor ``x``."""
    if MK.shape[0] == 0:
        return False
    t = MK[2 + m + op * ((MK.shape[0] - 2 - m) // 4) + x]
    return t >= MK[2 + r] and t >= MK[1]


@njit(cache=True, inline="always")
def _tested(MK, m, op, x):
    """Operator ``op`` found no move for anchor ``x`` now."""
    if MK.shape[0] > 0:
        MK[2 + m + op * ((MK.shape[0] - 2 - m) // 4) + x] = MK[0]


# ------------------------------------------------------------------------------- 2-opt


@njit(cache=True)
def _two_opt_pass(R, K, PF, WK, TOT, dist, time, work, m, wd, wt, tol,
                  budget, MK):
    """2-opt inside every route, best reversal per first edge; returns moves applied."""
    moves = 0
    tv, tix = _top3(TOT, m)  # kept current: recomputed after each move only
    crit = tix[0] if MK.shape[0] > 0 else _NONE
    for r in range(m):
        if r != crit and _unchanged(MK, m, 0, r, r):
            continue
        i = np.int64(0)
        while i < K[r] - 1 and moves < budget:
            k = K[r]
            a = R[r, i]
            b = R[r, i + 1]
            omax = _max_excl(tv, tix, r, _NONE)
            curmax = max(omax, TOT[3, r])
            bdp, bds, bj = 0.0, 0.0, np.int64(-1)
            for j in range(i + 2, k + 1):
                c = R[r, j]
                e = R[r, j + 1]
                dd = (dist[a, c] + dist[b, e] - dist[a, b] - dist[c, e]
                      + (PF[1, r, j] - PF[1, r, i + 1]) - (PF[0, r, j] - PF[0, r, i + 1]))
                dt = (time[a, c] + time[b, e] - time[a, b] - time[c, e]
                      + (PF[3, r, j] - PF[3, r, i + 1]) - (PF[2, r, j] - PF[2, r, i + 1]))
                t1 = TOT[3, r] + dt
                dp, ds = _gain(wd, wt, dd, dt, t1, t1, omax, curmax)
                if _acceptable(dp, ds, tol) and _better(dp, ds, bdp, bds, tol):
                    bdp, bds, bj = dp, ds, j
            if bj < 0:
                i += 1
                continue
            lo, hi = i + 1, bj
            while lo < hi:
                tmp = R[r, lo]
                R[r, lo] = R[r, hi]
                R[r, hi] = tmp
                lo += 1
                hi -= 1
            _prefix(r, R, K, PF, WK, TOT, dist, time, work, m)
            tv, tix = _top3(TOT, m)
            _stamp(MK, r)
            moves += 1
        if moves < budget:
            _tested(MK, m, 0, r)
    return moves


# ------------------------------------------------------------------------------ Or-opt


@njit(cache=True)
def _move_segment(R, K, r1, i, L, r2, p, rev, buf):
    """Move tasks at positions i..i+L-1 of r1 after position p of r2 (p before removal)."""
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


@njit(cache=True)
def _locate(R, K, m, r, RT, PS):
    """Route and position of every task of route ``r`` into ``RT``/``PS`` (by terminal)."""
    for p in range(1, K[r] + 1):
        RT[R[r, p]] = r
        PS[R[r, p]] = p


@njit(cache=True)
def _top3(TOT, m):
    """The three longest effective route times and their routes (-1 where none)."""
    v = np.full(3, -1.0)
    ix = np.full(3, -1, dtype=np.int64)
    for d in range(m):
        t = TOT[3, d]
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
def _max_excl(v, ix, r1, r2):
    """Longest route time among routes other than ``r1`` and ``r2`` from :func:`_top3`."""
    for k in range(3):
        if ix[k] != r1 and ix[k] != r2:
            return max(v[k], 0.0)
    return 0.0


@njit(cache=True)
def _or_opt_pass(R, K, PF, WK, TOT, dist, time, work, m, wd, wt, tol,
                 budget, wq, lo, hi, may_open, may_empty, buf, NB, SN, RT, PS, CR, CP,
                 MK):
    """Or-opt of segments of 1-3 tasks, best insertion per segment start; moves applied.

    A move may empty its route (when ``may_empty``; a drone fewer, while at least ``lo``
    fly) or give an idle drone its first tasks (when ``may_open``; a drone more, while
    at most ``hi`` fly); each drone costs ``wq``. Insertion places (granular): after or
    before each of the segment's first task's neighbours ``NB[task - m]`` (terminals),
    and first in the routes of its nearest stations ``SN[task - m]`` (every route when
    ``SN`` holds all stations).
    """
    moves = 0
    n = RT.shape[0]
    fly = np.int64(0)
    for d in range(m):
        if K[d] > 0:
            fly += 1
        _locate(R, K, m, d, RT, PS)
    kn = NB.shape[1]
    CF = np.empty((CR.shape[0], 9))  # per candidate place, see below
    tv, tix = _top3(TOT, m)  # kept current: recomputed after each move only
    for r1 in range(m):
        i = np.int64(1)
        while i <= K[r1] and moves < budget:
            k1 = K[r1]
            curmax = max(tv[0], 0.0)
            bdp, bds = 0.0, 0.0
            bL, br2, bp, brev = np.int64(-1), np.int64(-1), np.int64(-1), np.int64(0)
            # candidate places (route, position after which to insert)
            nc = 0
            s_first = R[r1, i]
            if SN.shape[1] >= m:
                for d in range(m):
                    CR[nc] = d
                    CP[nc] = 0
                    nc += 1
            else:
                for t in range(SN.shape[1]):
                    CR[nc] = SN[s_first - m, t]
                    CP[nc] = 0
                    nc += 1
            for t in range(kn):
                u = NB[s_first - m, t]
                if u < 0 or u >= n:
                    continue
                ru = RT[u]
                CR[nc] = ru
                CP[nc] = PS[u]
                nc += 1
                if PS[u] > 1:
                    CR[nc] = ru
                    CP[nc] = PS[u] - 1
                    nc += 1
            if r1 != tix[0] and _unchanged(MK, m, 1, s_first, r1):
                fresh = True
                for c in range(nc):
                    if CR[c] == tix[0] or not _unchanged(MK, m, 1, s_first, CR[c]):
                        fresh = False
                        break
                if fresh:
                    i += 1
                    continue
            # what a candidate's moves share whatever the segment's length: the route's
            # totals, the longest other route and the legs at the place and to its first
            # task (the same values the moves would read, read once)
            s0 = R[r1, i]
            for c in range(nc):
                r2 = CR[c]
                u = R[r2, CP[c]]
                v = R[r2, CP[c] + 1]
                CF[c, 0] = _max_excl(tv, tix, r1, r2)
                CF[c, 1] = TOT[0, r2] - TOT[2, r2]
                CF[c, 2] = TOT[1, r2] - TOT[3, r2]
                CF[c, 3] = dist[u, v]
                CF[c, 4] = time[u, v]
                CF[c, 5] = dist[u, s0]
                CF[c, 6] = time[u, s0]
                CF[c, 7] = dist[s0, v]
                CF[c, 8] = time[s0, v]
            for L in range(1, 4):
                if i + L - 1 > k1:
                    break
                prev = R[r1, i - 1]
                sl = R[r1, i + L - 1]
                nxt = R[r1, i + L]
                rem_d = dist[prev, nxt] - dist[prev, s0] - dist[sl, nxt]
                rem_t = time[prev, nxt] - time[prev, s0] - time[sl, nxt]
                in_fd = PF[0, r1, i + L - 1] - PF[0, r1, i]
                in_bd = PF[1, r1, i + L - 1] - PF[1, r1, i]
                in_ft = PF[2, r1, i + L - 1] - PF[2, r1, i]
                in_bt = PF[3, r1, i + L - 1] - PF[3, r1, i]
                w = WK[r1, i + L - 1] - WK[r1, i - 1]
                t1_out = TOT[3, r1] + rem_t - in_ft - w
                out_d = rem_d - in_fd
                out_t = rem_t - in_ft
                e_t1_out, e_out_d, e_out_t = 0.0, 0.0, 0.0
                if k1 == L:  # r1 empties (when the segment leaves it): it no longer flies
                    e_t1_out = 0.0
                    e_out_d = -TOT[2, r1]
                    e_out_t = -TOT[3, r1] + w
                for c in range(nc):
                    r2 = CR[c]
                    p = CP[c]
                    k2 = K[r2]
                    if r2 == r1 and i - 1 <= p <= i + L - 1:
                        continue
                    # change of the fleet: r1 emptied (-1), r2 opened (+1)
                    dk = np.int64(0)
                    o_d, o_t, o_t1 = out_d, out_t, t1_out
                    if r2 != r1:
                        if k1 == L:
                            if not may_empty:
                                continue
                            dk -= 1
                            o_d, o_t, o_t1 = e_out_d, e_out_t, e_t1_out
                        if k2 == 0:
                            if not may_open:
                                continue
                            dk += 1
                        if fly + dk < lo or fly + dk > hi:
                            continue
                    omax = CF[c, 0]
                    # an idle route's raw totals are its start -> end leg, its effective 0
                    base_d = CF[c, 1]
                    base_t = CF[c, 2]
                    t2_in = TOT[1, r2] + w
                    u = R[r2, p]
                    v = R[r2, p + 1]
                    for rev in range(2):
                        if rev == 1 and L == 1:
                            break
                        if rev == 0:
                            e_d = CF[c, 5] + dist[sl, v] - CF[c, 3]
                            e_t = CF[c, 6] + time[sl, v] - CF[c, 4]
                            sd, st = in_fd, in_ft
                        else:
                            e_d = dist[u, sl] + CF[c, 7] - CF[c, 3]
                            e_t = time[u, sl] + CF[c, 8] - CF[c, 4]
                            sd, st = in_bd, in_bt
                        if r2 == r1:
                            dd = rem_d + e_d + sd - in_fd
                            dt = rem_t + e_t + st - in_ft
                            t1 = TOT[3, r1] + dt
                            dp, ds = _gain(wd, wt, dd, dt, t1, t1, omax, curmax)
                        else:
                            dd = o_d + base_d + e_d + sd
                            dt = o_t + base_t + e_t + st
                            dp, ds = _gain(wd, wt, dd, dt, o_t1, t2_in + e_t + st,
                                           omax, curmax)
                            dp += wq * dk
                            ds += wq * dk
                        if _acceptable(dp, ds, tol) and _better(dp, ds, bdp, bds, tol):
                            bdp, bds = dp, ds
                            bL, br2, bp, brev = L, r2, p, rev
            if bL < 0:
                _tested(MK, m, 1, s_first)
                i += 1
                continue
            if br2 != r1:
                dfly = (1 if K[br2] == 0 else 0) - (1 if K[r1] == bL else 0)
                fly += dfly
                if dfly != 0:
                    _stamp_all(MK)
            _stamp(MK, r1)
            _stamp(MK, br2)
            _move_segment(R, K, r1, i, bL, br2, bp, brev == 1, buf)
            _prefix(r1, R, K, PF, WK, TOT, dist, time, work, m)
            _locate(R, K, m, r1, RT, PS)
            if br2 != r1:
                _prefix(br2, R, K, PF, WK, TOT, dist, time, work, m)
                _locate(R, K, m, br2, RT, PS)
            tv, tix = _top3(TOT, m)
            moves += 1
    return moves


# ------------------------------------------------------------------- swap between routes


@njit(cache=True)
def _swap_pass(R, K, PF, WK, TOT, dist, time, work, m, wd, wt, tol,
               budget, NB, RT, PS, MK):
    """Exchange two single tasks of different routes, best partner per task among the
    task's neighbours ``NB`` (granular)."""
    moves = 0
    n = RT.shape[0]
    for d in range(m):
        _locate(R, K, m, d, RT, PS)
    kn = NB.shape[1]
    tv, tix = _top3(TOT, m)  # kept current: recomputed after each move only
    for r1 in range(m):
        i = np.int64(1)
        while i <= K[r1] and moves < budget:
            x = R[r1, i]
            p1 = R[r1, i - 1]
            n1 = R[r1, i + 1]
            wx = work[x - m]
            if r1 != tix[0] and _unchanged(MK, m, 2, x, r1):
                fresh = True
                for t in range(kn):
                    y = NB[x - m, t]
                    if m <= y < n and (RT[y] == tix[0] or not _unchanged(MK, m, 2, x, RT[y])):
                        fresh = False
                        break
                if fresh:
                    i += 1
                    continue
            curmax = max(tv[0], 0.0)
            bdp, bds, br2, bj = 0.0, 0.0, np.int64(-1), np.int64(-1)
            for t in range(kn):
                y = NB[x - m, t]
                if y < 0 or y >= n:
                    continue
                r2 = RT[y]
                if r2 == r1:
                    continue
                j = PS[y]
                omax = _max_excl(tv, tix, r1, r2)
                p2 = R[r2, j - 1]
                n2 = R[r2, j + 1]
                wy = work[y - m]
                dd1 = dist[p1, y] + dist[y, n1] - dist[p1, x] - dist[x, n1]
                dt1 = time[p1, y] + time[y, n1] - time[p1, x] - time[x, n1] + wy - wx
                dd2 = dist[p2, x] + dist[x, n2] - dist[p2, y] - dist[y, n2]
                dt2 = time[p2, x] + time[x, n2] - time[p2, y] - time[y, n2] + wx - wy
                dp, ds = _gain(wd, wt, dd1 + dd2, dt1 + dt2, TOT[3, r1] + dt1,
                               TOT[3, r2] + dt2, omax, curmax)
                if _acceptable(dp, ds, tol) and _better(dp, ds, bdp, bds, tol):
                    bdp, bds, br2, bj = dp, ds, r2, j
            if br2 < 0:
                _tested(MK, m, 2, x)
                i += 1
                continue
            _stamp(MK, r1)
            _stamp(MK, br2)
            R[r1, i] = R[br2, bj]
            R[br2, bj] = x
            _prefix(r1, R, K, PF, WK, TOT, dist, time, work, m)
            _prefix(br2, R, K, PF, WK, TOT, dist, time, work, m)
            RT[x], PS[x] = br2, bj
            RT[R[r1, i]], PS[R[r1, i]] = r1, i
            tv, tix = _top3(TOT, m)
            moves += 1
    return moves


# --------------------------------------------------------------------------------- 2-opt*


@njit(cache=True)
def _apply_star(R, K, r1, i, r2, j, variant, buf1, buf2):
    """Rebuild routes r1 and r2 after a 2-opt* move cutting r1 after i and r2 after j.

    variant 0: r1 head (0..i) + r2 tail (j+1..K2) + end1; r2 head (0..j) + r1 tail + end2.
    variant 1: r1 head + reversed r2 tasks 1..j + end1; start2 + reversed r1 tasks
    i+1..K1 + r2 tail (j+1..K2) + end2.
    """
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
        for t in range(n1):
            R[r1, i + 1 + t] = buf1[t]
        R[r1, i + 1 + n1] = end1
        K[r1] = i + n1
        for t in range(n2):
            R[r2, j + 1 + t] = buf2[t]
        R[r2, j + 1 + n2] = end2
        K[r2] = j + n2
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
        for t in range(n1):
            R[r1, i + 1 + t] = buf1[t]
        R[r1, i + 1 + n1] = end1
        K[r1] = i + n1
        for t in range(n2):
            R[r2, 1 + t] = buf2[t]
        R[r2, 1 + n2] = end2
        K[r2] = n2


@njit(cache=True)
def _two_opt_star_pass(R, K, PF, WK, TOT, dist, time, work, m, wd, wt, tol,
                       budget, allow_new, buf1, buf2, MK):
    """2-opt* between routes (see :func:`_apply_star`); returns the moves applied.

    For each cut of the first route the best cut of another route is taken.
    """
    moves = 0
    tv, tix = _top3(TOT, m)  # kept current: recomputed after each move only
    for r1 in range(m):
        if K[r1] == 0:
            continue
        i = np.int64(0)
        while i <= K[r1] and moves < budget:
            k1 = K[r1]
            a1 = R[r1, i]
            end1 = R[r1, k1 + 1]
            hd_d = PF[0, r1, i]
            hd_t = PF[2, r1, i] + WK[r1, i]
            w_tail1 = WK[r1, k1] - WK[r1, i]
            curmax = max(tv[0], 0.0)
            bdp, bds, br2, bj, bv = 0.0, 0.0, np.int64(-1), np.int64(-1), np.int64(-1)
            for r2 in range(m):
                k2 = K[r2]
                if r2 == r1 or (k2 == 0 and not allow_new):
                    continue
                omax = _max_excl(tv, tix, r1, r2)
                start2 = R[r2, 0]
                end2 = R[r2, k2 + 1]
                base_d = TOT[2, r1] + TOT[2, r2]
                base_t = TOT[3, r1] + TOT[3, r2]
                # r1's tail: forward after r2's head (x0, entered at tgt0) or reversed
                # before r2's tail (y1, left from src1)
                if i < k1:
                    b1 = R[r1, i + 1]
                    z1 = R[r1, k1]
                    x0_d = PF[0, r1, k1] - PF[0, r1, i + 1] + dist[z1, end2]
                    x0_t = PF[2, r1, k1] - PF[2, r1, i + 1] + time[z1, end2] + w_tail1
                    y1_d = dist[start2, z1] + PF[1, r1, k1] - PF[1, r1, i + 1]
                    y1_t = time[start2, z1] + PF[3, r1, k1] - PF[3, r1, i + 1] + w_tail1
                    tgt0 = b1
                    src1 = b1
                else:
                    x0_d, x0_t, y1_d, y1_t = 0.0, 0.0, 0.0, 0.0
                    tgt0 = end2
                    src1 = start2
                sym = r2 > r1 or k2 == 0  # variant 0 is symmetric in (r1, i), (r2, j)
                for j in range(k2 + 1):
                    c2 = R[r2, j]
                    nx2 = R[r2, j + 1]
                    if sym and not (i == k1 and j == k2) and i + k2 - j > 0 \
                            and j + k1 - i > 0:
                        if j < k2:
                            z2 = R[r2, k2]
                            d1 = hd_d + dist[a1, nx2] + PF[0, r2, k2] - PF[0, r2, j + 1] \
                                + dist[z2, end1]
                            t1 = hd_t + time[a1, nx2] + PF[2, r2, k2] - PF[2, r2, j + 1] \
                                + time[z2, end1] + WK[r2, k2] - WK[r2, j]
                        else:
                            d1 = hd_d + dist[a1, end1]
                            t1 = hd_t + time[a1, end1]
                        d2 = PF[0, r2, j] + dist[c2, tgt0] + x0_d
                        t2 = PF[2, r2, j] + WK[r2, j] + time[c2, tgt0] + x0_t
                        dp, ds = _gain(wd, wt, d1 + d2 - base_d, t1 + t2 - base_t, t1, t2,
                                       omax, curmax)
                        if _acceptable(dp, ds, tol) and _better(dp, ds, bdp, bds, tol):
                            bdp, bds, br2, bj, bv = dp, ds, r2, j, np.int64(0)
                    if not (i == k1 and j == 0) and i + j > 0 and k1 - i + k2 - j > 0:
                        if j >= 1:
                            f2 = R[r2, 1]
                            d1 = hd_d + dist[a1, c2] + PF[1, r2, j] - PF[1, r2, 1] \
                                + dist[f2, end1]
                            t1 = hd_t + time[a1, c2] + PF[3, r2, j] - PF[3, r2, 1] \
                                + time[f2, end1] + WK[r2, j]
                        else:
                            d1 = hd_d + dist[a1, end1]
                            t1 = hd_t + time[a1, end1]
                        d2 = y1_d + dist[src1, nx2] + PF[0, r2, k2 + 1] - PF[0, r2, j + 1]
                        t2 = y1_t + time[src1, nx2] + PF[2, r2, k2 + 1] - PF[2, r2, j + 1] \
                            + WK[r2, k2] - WK[r2, j]
                        dp, ds = _gain(wd, wt, d1 + d2 - base_d, t1 + t2 - base_t, t1, t2,
                                       omax, curmax)
                        if _acceptable(dp, ds, tol) and _better(dp, ds, bdp, bds, tol):
                            bdp, bds, br2, bj, bv = dp, ds, r2, j, np.int64(1)
            if br2 < 0:
                i += 1
                continue
            _apply_star(R, K, r1, i, br2, bj, bv, buf1, buf2)
            _prefix(r1, R, K, PF, WK, TOT, dist, time, work, m)
            _prefix(br2, R, K, PF, WK, TOT, dist, time, work, m)
            tv, tix = _top3(TOT, m)
            _stamp(MK, r1)
            _stamp(MK, br2)
            moves += 1
    return moves


@njit(cache=True, inline="always")
def _star_anchor(R, K, PF, WK, TOT, dist, time, r1, i):
    """What every 2-opt* move cutting r1 after i reads of r1 (:func:`_star_gain`): its
    nodes ``(k1, a1, end1, b1, z1)`` and sums ``(hd_d, hd_t, w_tail1, d1, t1, PF[0..3, r1,
    k1] and PF[0..3, r1, i + 1] interleaved, TOT[2, r1], TOT[3, r1])``, ``d1``/``t1`` r1's
    distance/time when it keeps its head alone."""
    k1 = K[r1]
    a1 = R[r1, i]
    end1 = R[r1, k1 + 1]
    hd_d = PF[0, r1, i]
    hd_t = PF[2, r1, i] + WK[r1, i]
    nodes = (k1, a1, end1, R[r1, i + 1], R[r1, k1])
    sums = (hd_d, hd_t, WK[r1, k1] - WK[r1, i], hd_d + dist[a1, end1], hd_t + time[a1, end1],
            PF[0, r1, k1], PF[0, r1, i + 1], PF[1, r1, k1], PF[1, r1, i + 1],
            PF[2, r1, k1], PF[2, r1, i + 1], PF[3, r1, k1], PF[3, r1, i + 1],
            TOT[2, r1], TOT[3, r1])
    return nodes, sums


@njit(cache=True, inline="always")
def _star_gain(R, K, PF, WK, TOT, dist, time, nodes, sums, i, r2, j, variant, wd, wt, omax,
               curmax):
    """(objective, tie-break) change of the 2-opt* move cutting r1 after i and r2 after j
    (:func:`_apply_star`), both routes flying, r1 read once per cut
    (:func:`_star_anchor`); the same sums as :func:`_two_opt_star_pass`."""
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
    return _gain(wd, wt, d1 + d2 - sums[13] - TOT[2, r2], t1 + t2 - sums[14] - TOT[3, r2],
                 t1, t2, omax, curmax)


@njit(cache=True, inline="always")
def _star_valid(k1, i, k2, j, variant):
    """Whether the 2-opt* move leaves both routes with a task and changes them."""
    if j < 0 or j > k2:
        return False
    if variant == 0:
        return not (i == k1 and j == k2) and i + k2 - j > 0 and j + k1 - i > 0
    return not (i == k1 and j == 0) and i + j > 0 and k1 - i + k2 - j > 0


@njit(cache=True)
def _two_opt_star_granular(R, K, PF, WK, TOT, dist, time, work, m, wd, wt, tol, budget, NB,
                           RT, PS, buf1, buf2, MK):
    """2-opt* between flying routes on granular neighbourhoods; returns the moves applied.

    For each cut of the first route (after ``a``, before ``b``) only the cuts of another
    route that create an edge from ``a`` or ``b`` to one of its neighbours ``NB`` are
    priced (as PyVRP and HGS do), so a pass costs O(n |NB|) instead of O(n^2).
    """
    moves = 0
    n = RT.shape[0]
    kn = NB.shape[1]
    for d in range(m):
        _locate(R, K, m, d, RT, PS)
    tv, tix = _top3(TOT, m)  # kept current: recomputed after each move only
    for r1 in range(m):
        i = np.int64(0)
        while i <= K[r1] and moves < budget:
            k1 = K[r1]
            if k1 == 0:
                break
            a1 = R[r1, i]
            if r1 != tix[0] and _unchanged(MK, m, 3, a1, r1):
                fresh = True
                for side in range(2):
                    x = R[r1, i + side]
                    if x < m or (side == 1 and i == k1):
                        continue
                    for t in range(kn):
                        v = NB[x - m, t]
                        if m <= v < n and (RT[v] == tix[0]
                                           or not _unchanged(MK, m, 3, a1, RT[v])):
                            fresh = False
                            break
                if fresh:
                    i += 1
                    continue
            curmax = max(tv[0], 0.0)
            bdp, bds, br2, bj, bv = 0.0, 0.0, np.int64(-1), np.int64(-1), np.int64(-1)
            nodes, sums = _star_anchor(R, K, PF, WK, TOT, dist, time, r1, i)
            for side in range(2):
                # side 0: new edges from a = R[r1, i]; side 1: from b = R[r1, i + 1]
                x = R[r1, i + side]
                if x < m or (side == 1 and i == k1):
                    continue
                for t in range(kn):
                    v = NB[x - m, t]
                    if v < m or v >= n:
                        continue
                    r2 = RT[v]
                    if r2 == r1 or K[r2] == 0:
                        continue
                    omax = _max_excl(tv, tix, r1, r2)
                    for variant in range(2):
                        # the cut of r2 that makes the edge x - v
                        j = PS[v] - 1 if (variant == 0) == (side == 0) else PS[v]
                        if not _star_valid(k1, i, K[r2], j, variant):
                            continue
                        dp, ds = _star_gain(R, K, PF, WK, TOT, dist, time, nodes, sums, i,
                                            r2, j, variant, wd, wt, omax, curmax)
                        if _acceptable(dp, ds, tol) and _better(dp, ds, bdp, bds, tol):
                            bdp, bds, br2, bj, bv = dp, ds, r2, j, np.int64(variant)
            if br2 < 0:
                _tested(MK, m, 3, a1)
                i += 1
                continue
            _stamp(MK, r1)
            _stamp(MK, br2)
            _apply_star(R, K, r1, i, br2, bj, bv, buf1, buf2)
            _prefix(r1, R, K, PF, WK, TOT, dist, time, work, m)
            _prefix(br2, R, K, PF, WK, TOT, dist, time, work, m)
            _locate(R, K, m, r1, RT, PS)
            _locate(R, K, m, br2, RT, PS)
            tv, tix = _top3(TOT, m)
            moves += 1
    return moves


# ------------------------------------------------------------------------------- descent


@njit(cache=True)
def _descend(R, K, PF, WK, TOT, dist, time, work, m, wd, wt, tol,
             max_moves, allow_new, buf1, buf2, wq, lo, hi, NB, SN, fleet_moves, MK,
             granular):
    """Apply the neighbourhoods in turn until none improves or ``max_moves`` are made.

    ``NB``/``SN``: the granular neighbour tasks and stations of every task. With
    ``granular`` and no idle drone allowed tasks, 2-opt* is the granular one
    (:func:`_two_opt_star_granular`). ``MK``: the don't-look marks (empty: none).

    With ``fleet_moves`` Or-opt may empty a route or open an idle drone, keeping ``lo`` to
    ``hi`` drones flying at ``wq`` each; without, no route empties. Idle drones get
    tasks (Or-opt and 2-opt*, the latter as if drones were free) when ``allow_new``.
    """
    moves = 0
    RT = np.zeros(dist.shape[0], dtype=np.int64)  # route and position, by terminal
    PS = np.zeros(RT.shape[0], dtype=np.int64)
    CR = np.empty(m + 2 * NB.shape[1], dtype=np.int64)
    CP = np.empty(m + 2 * NB.shape[1], dtype=np.int64)
    granular = granular and not allow_new
    while moves < max_moves:
        before = moves
        moves += _two_opt_pass(R, K, PF, WK, TOT, dist, time, work, m, wd,
                               wt, tol, max_moves - moves, MK)
        moves += _or_opt_pass(R, K, PF, WK, TOT, dist, time, work, m, wd,
                              wt, tol, max_moves - moves, wq, lo, hi,
                              fleet_moves or allow_new, fleet_moves, buf1, NB, SN, RT, PS, CR,
                              CP, MK)
        flying = 0
        for d in range(m):
            if K[d] > 0:
                flying += 1
        if flying >= 2:
            moves += _swap_pass(R, K, PF, WK, TOT, dist, time, work, m, wd,
                                wt, tol, max_moves - moves, NB, RT, PS, MK)
        if granular:
            if flying >= 2:
                moves += _two_opt_star_granular(R, K, PF, WK, TOT, dist, time, work, m, wd,
                                                wt, tol, max_moves - moves, NB, RT, PS, buf1,
                                                buf2, MK)
        elif flying >= 2 or (allow_new and flying < m):
            moves += _two_opt_star_pass(R, K, PF, WK, TOT, dist, time, work,
                                        m, wd, wt, tol, max_moves - moves, allow_new, buf1,
                                        buf2, MK)
        if moves == before:
            break
    return moves


@njit(cache=True)
def _all_neighbours(m, n):
    """Every other task as a neighbour of each task (the complete neighbourhoods)."""
    NB = np.empty((n, max(n - 1, 1)), dtype=np.int64)
    NB[:] = -1
    for a in range(n):
        c = 0
        for b in range(n):
            if b != a:
                NB[a, c] = m + b
                c += 1
    return NB


@njit(cache=True)
def _all_stations(m, n):
    """Every station as a neighbour of each task."""
    SN = np.empty((n, m), dtype=np.int64)
    for a in range(n):
        for d in range(m):
            SN[a, d] = d
    return SN


def _nearest_columns(cost: np.ndarray, k: int) -> np.ndarray:
    """Per row of ``cost``, the columns of its ``k`` smallest entries, smallest first
    (ties in column order), as C-contiguous int64."""
    near = np.argpartition(cost, k - 1, axis=1)[:, :k]
    order = np.take_along_axis(cost, near, axis=1).argsort(axis=1, kind="stable")
    return np.ascontiguousarray(np.take_along_axis(near, order, axis=1), dtype=np.int64)


def station_neighbours(time_s: np.ndarray, m: int, k: int) -> np.ndarray:
    """The ``k`` nearest stations of each task, by mean flight time both ways.

    Parameters
    ----------
    time_s
        ``(m+n, m+n)`` leg times; stations first.
    m
        Number of stations.
    k
        Stations per task (all of them when ``k >= m``).

    Returns
    -------
    numpy.ndarray
        ``(n, min(k, m))`` int64 station indices, nearest first: where Or-opt may put a
        segment first in a route (or open an idle drone).
    """
    t = np.asarray(time_s, dtype=np.float64)
    sym = t[m:, :m] + t[:m, m:].T
    k = max(1, min(int(k), m))
    if k == m:
        return np.ascontiguousarray(np.broadcast_to(np.arange(m), sym.shape), dtype=np.int64)
    return _nearest_columns(sym, k)


def granular_neighbours(time_s: np.ndarray, m: int, k: int) -> np.ndarray:
    """The ``k`` nearest other tasks of each task, by mean flight time both ways.

    Parameters
    ----------
    time_s
        ``(m+n, m+n)`` leg times; stations first.
    m
        Number of stations.
    k
        Neighbours per task (all other tasks when ``k >= n - 1``).

    Returns
    -------
    numpy.ndarray
        ``(n, min(k, n-1))`` int64 terminal indices (``m + task``), nearest first; the
        local search's granular neighbourhoods.
    """
    t = np.asarray(time_s, dtype=np.float64)[m:, m:]
    n = t.shape[0]
    if n == 1:
        return np.full((1, 1), -1, dtype=np.int64)
    sym = t + t.T
    np.fill_diagonal(sym, np.inf)
    k = max(1, min(int(k), n - 1))
    return _nearest_columns(sym, k) + m


@njit(cache=True)
def _flying(K, m):
    """Drones with at least one task."""
    f = np.int64(0)
    for d in range(m):
        if K[d] > 0:
            f += 1
    return f


@njit(cache=True)
def _full_objective(TOT, K, m, wd, wt, wq):
    """Local objective plus ``wq`` per flying drone."""
    return _objective(TOT, m, wd, wt) + wq * _flying(K, m)


@njit(cache=True)
def improve_routes(order, alloc, time, dist, work, fixed_end, m, q2_over_D, q3_over_T, closed,
                   max_moves, allow_new):
    """Improve the routes of a chromosome by local search; in place; return the objective.

    Parameters
    ----------
    order, alloc
        The chromosome (int64, length n), overwritten with the improved routes: each
        drone's tasks in route order, drones in increasing index, ``alloc`` the drone.
    time, dist
        ``(m+n, m+n)`` leg times and distances; stations ``0..m-1``, task k is ``m+k``.
    work
        ``(n,)`` work time of each task.
    fixed_end
        ``(m,)`` end station of each drone (int64); ignored when ``closed``.
    m
        Number of stations (= drones).
    q2_over_D, q3_over_T
        Weights of the total distance and of the longest route time.
    closed
        Every drone returns to its own start station.
    max_moves
        Most improving moves to apply.
    allow_new
        Let idle drones receive tasks (the fleet can then grow; it never shrinks).

    Returns
    -------
    float
        The local objective of the improved routes (never more than before).
    """
    n = order.shape[0]
    R, K, PF, WK, TOT = _new_state(m, n)
    _load(order, alloc, m, fixed_end, closed, R, K)
    _refresh(R, K, PF, WK, TOT, dist, time, work, m)
    tol = 1e-11 * (1.0 + abs(_objective(TOT, m, q2_over_D, q3_over_T)))
    buf1 = np.empty(n + 2, dtype=np.int64)
    buf2 = np.empty(n + 2, dtype=np.int64)
    fly = _flying(K, m)
    _descend(R, K, PF, WK, TOT, dist, time, work, m, q2_over_D, q3_over_T,
             tol, max_moves, allow_new, buf1, buf2, 0.0, fly, m if allow_new else fly,
             _all_neighbours(m, n), _all_stations(m, n), False, np.empty(0, dtype=np.int64),
             False)
    _store(R, K, m, order, alloc)
    _refresh(R, K, PF, WK, TOT, dist, time, work, m)
    return _objective(TOT, m, q2_over_D, q3_over_T)


# ----------------------------------------------------------------- iterated local search


@njit(cache=True)
def _next_u64(rng):
    """One splitmix64 step on the state ``rng`` (a (1,) uint64 array)."""
    rng[0] += np.uint64(0x9E3779B97F4A7C15)
    z = rng[0]
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))


@njit(cache=True)
def _rand_int(rng, n):
    """Uniform integer in ``0..n-1``."""
    return np.int64(_next_u64(rng) >> np.uint64(11)) % n


@njit(cache=True)
def _rand_unit(rng):
    """Uniform float in [0, 1)."""
    return np.float64(_next_u64(rng) >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def _double_bridge(R, K, r, buf, rng):
    """A B C D -> A C B D on the tasks of route r (B, C non-empty, at most ~K/3 long)."""
    k = K[r]
    span = max(2, min(k // 3, 30))
    c1 = _rand_int(rng, k - 1)
    c2 = min(c1 + 1 + _rand_int(rng, span), k - 1)
    c3 = min(c2 + 1 + _rand_int(rng, span), k)
    # tasks at positions c1+1..c2 (B) and c2+1..c3 (C)
    n = 0
    for t in range(c2 + 1, c3 + 1):
        buf[n] = R[r, t]
        n += 1
    for t in range(c1 + 1, c2 + 1):
        buf[n] = R[r, t]
        n += 1
    for t in range(n):
        R[r, c1 + 1 + t] = buf[t]


@njit(cache=True)
def _perturb(R, K, m, allow_new, buf, rng, MK):
    """Random kick: a double bridge inside a route or a segment moved to another route."""
    n_fly = np.int64(0)
    n_big = np.int64(0)
    for d in range(m):
        if K[d] > 0:
            n_fly += 1
        if K[d] >= 4:
            n_big += 1
    if n_big > 0 and (n_fly < 2 or _rand_unit(rng) < 0.5):
        pick = _rand_int(rng, n_big)
        for d in range(m):
            if K[d] >= 4:
                if pick == 0:
                    _double_bridge(R, K, d, buf, rng)
                    _stamp(MK, d)
                    return
                pick -= 1
    # segment relocations between routes, never emptying one
    for _ in range(2):
        n_src = np.int64(0)
        for d in range(m):
            if K[d] >= 2:
                n_src += 1
        if n_src == 0:
            return
        pick = _rand_int(rng, n_src)
        r1 = np.int64(-1)
        for d in range(m):
            if K[d] >= 2:
                if pick == 0:
                    r1 = d
                    break
                pick -= 1
        n_dst = np.int64(0)
        for d in range(m):
            if d != r1 and (K[d] > 0 or allow_new):
                n_dst += 1
        if n_dst == 0:
            return
        pick = _rand_int(rng, n_dst)
        r2 = np.int64(-1)
        for d in range(m):
            if d != r1 and (K[d] > 0 or allow_new):
                if pick == 0:
                    r2 = d
                    break
                pick -= 1
        L = 1 + _rand_int(rng, min(3, K[r1] - 1))
        i = 1 + _rand_int(rng, K[r1] - L + 1)
        p = _rand_int(rng, K[r2] + 1)
        if K[r2] == 0:
            _stamp_all(MK)
        _stamp(MK, r1)
        _stamp(MK, r2)
        _move_segment(R, K, r1, i, L, r2, p, _rand_unit(rng) < 0.5, buf)


@njit(cache=True)
def iterated_local_search(order, alloc, time, dist, work, fixed_end, m, q2_over_D, q3_over_T,
                          closed, iterations, seed, allow_new):
    """Descent, then ``iterations`` rounds of perturbation and descent; keep the best.

    A perturbation is a double bridge inside a route (segments of at most 30 tasks) or,
    with several drones flying, two random segment relocations between routes. A trial
    replaces the current routes when it is no worse than them or within
    :data:`ACCEPT_SLACK` of the best so far. The best routes are written back into the
    chromosome as in :func:`improve_routes`.

    Parameters
    ----------
    order, alloc, time, dist, work, fixed_end, m, q2_over_D, q3_over_T, closed, allow_new
        As in :func:`improve_routes`.
    iterations
        Perturbation rounds (0: a plain descent).
    seed
        Seed of the perturbations' own generator; the same seed gives the same result.

    Returns
    -------
    float
        The local objective of the best routes (never more than before).
    """
    R, K, PF, WK, TOT = _new_state(m, order.shape[0])
    _load(order, alloc, m, fixed_end, closed, R, K)
    fly = _flying(K, m)
    return fleet_local_search(order, alloc, time, dist, work, fixed_end, m, q2_over_D,
                              q3_over_T, 0.0, fly, m if allow_new else fly, closed,
                              iterations, seed, allow_new,
                              _all_neighbours(m, order.shape[0]),
                              _all_stations(m, order.shape[0]), False, False)


@njit(cache=True)
def fleet_local_search(order, alloc, time, dist, work, fixed_end, m, q2_over_D, q3_over_T,
                       wq, lo, hi, closed, iterations, seed, allow_new, NB, SN, fleet_moves,
                       granular):
    """:func:`iterated_local_search` with the fleet size in the objective.

    Each flying drone costs ``wq``; with ``fleet_moves`` Or-opt may empty a route or give
    an idle drone tasks, while ``lo`` to ``hi`` drones fly. ``allow_new`` lets
    2-opt* and the perturbations give idle drones tasks too (2-opt* then ignores ``wq``;
    the descent's other moves and the acceptance test count it). ``NB``: the granular
    neighbour lists (:func:`granular_neighbours`), ``SN`` the nearest stations
    (:func:`station_neighbours`); ``granular``: 2-opt* on neighbour edges and the
    don't-look marks. Returns the objective with ``wq`` per flying drone.
    """
    rng = np.empty(1, dtype=np.uint64)
    rng[0] = np.uint64(seed)
    n = order.shape[0]
    wd, wt = q2_over_D, q3_over_T
    R, K, PF, WK, TOT = _new_state(m, n)
    _load(order, alloc, m, fixed_end, closed, R, K)
    _refresh(R, K, PF, WK, TOT, dist, time, work, m)
    tol = 1e-11 * (1.0 + abs(_full_objective(TOT, K, m, wd, wt, wq)))
    buf1 = np.empty(n + 2, dtype=np.int64)
    buf2 = np.empty(n + 2, dtype=np.int64)
    big = np.int64(1 << 40)
    # don't-look marks when granular (large instances)
    MK = _new_marks(m, dist.shape[0]) if granular and not allow_new else \
        np.empty(0, dtype=np.int64)
    _descend(R, K, PF, WK, TOT, dist, time, work, m, wd, wt, tol, big,
             allow_new, buf1, buf2, wq, lo, hi, NB, SN, fleet_moves, MK, granular)
    cur = _full_objective(TOT, K, m, wd, wt, wq)
    best = cur
    best_R, best_K = R, K  # copies only when there are perturbation rounds
    cur_R, cur_K = R, K
    if iterations > 0:
        cur_R = np.empty_like(R)
        cur_K = np.empty_like(K)
        best_R = np.empty_like(R)
        best_K = np.empty_like(K)
        _copy_routes(R, K, cur_R, cur_K)
        _copy_routes(R, K, best_R, best_K)
    for _ in range(iterations):
        clock = MK[0] if MK.shape[0] > 0 else 0
        _perturb(R, K, m, allow_new and _flying(K, m) < hi, buf1, rng, MK)
        _refresh(R, K, PF, WK, TOT, dist, time, work, m)
        _descend(R, K, PF, WK, TOT, dist, time, work, m, wd, wt, tol, big,
                 allow_new, buf1, buf2, wq, lo, hi, NB, SN, fleet_moves, MK, granular)
        f = _full_objective(TOT, K, m, wd, wt, wq)
        if f <= cur + tol or f < best * (1.0 + ACCEPT_SLACK):
            cur = f
            _copy_routes(R, K, cur_R, cur_K)
            if f < best - tol:
                best = f
                _copy_routes(R, K, best_R, best_K)
        else:
            _copy_routes(cur_R, cur_K, R, K)
            # the routes the trial changed are back as they were: changed again
            for d in range(m if MK.shape[0] > 0 else 0):
                if MK[2 + d] > clock:
                    _stamp(MK, d)
    _store(best_R, best_K, m, order, alloc)
    _refresh(best_R, best_K, PF, WK, TOT, dist, time, work, m)
    return _full_objective(TOT, best_K, m, wd, wt, wq)


# ------------------------------------------------------------------------ the GA's entry


@njit(cache=True, nogil=True)
def improve_chromosome(order, alloc, time, dist, work, endurance, swap, m, closed, min_uavs,
                       max_uavs, q, scales, iterations, seed, NB, SN, granular):
    """The GA's memetic step: descent or ILS on one chromosome; return its decoded F.

    The end stations are the decoder's for the chromosome as given, kept fixed during the
    search; the local objective weighs distance by ``q[1] / scales[1]`` and the longest
    route time by ``q[2] / scales[2]``. The chromosome changes, in place, only when its
    decoded F (recharge stops and end assignment included) does not get worse.

    Parameters
    ----------
    order, alloc
        The chromosome (int64), improved in place.
    time, dist, work, endurance, swap, m, closed, min_uavs, max_uavs, q, scales
        The decoder's arguments, in its order (``DecoderData.args()`` in :mod:`.deap_ga`).
    iterations
        0 for a plain descent (:func:`improve_routes`), else the rounds of
        :func:`iterated_local_search`.
    seed
        Seed of the perturbations.
    NB
        Granular neighbour lists (:func:`granular_neighbours`).
    SN
        Nearest stations of each task (:func:`station_neighbours`).
    granular
        Granular 2-opt* and don't-look marks (the GA: above :data:`GRANULAR_TASKS`).

    Returns
    -------
    float
        The decoded F of the chromosome on return.
    """
    f0, _, _, ends = decode_one(order, alloc, time, dist, work, endurance, swap, m, closed,
                                min_uavs, max_uavs, q, scales)
    new_order = order.copy()
    new_alloc = alloc.copy()
    wd = q[1] / scales[1]
    wt = q[2] / scales[2]
    wq = q[0] / scales[0]
    best = f0
    for rnd in range(3):
        # the end stations follow the routes: search, re-decode (ends re-assigned), again
        fleet_local_search(new_order, new_alloc, time, dist, work, ends, m, wd, wt, wq,
                           np.int64(min_uavs), np.int64(max_uavs), closed,
                           iterations if rnd == 0 else 0, seed + rnd, np.bool_(False), NB,
                           SN, np.bool_(True), granular)
        f1, _, _, ends = decode_one(new_order, new_alloc, time, dist, work, endurance, swap,
                                    m, closed, min_uavs, max_uavs, q, scales)
        if not f1 < best - 1e-12 * (1.0 + abs(best)):
            if f1 <= best:
                best = f1
                for pos in range(order.shape[0]):
                    order[pos] = new_order[pos]
                    alloc[pos] = new_alloc[pos]
            break
        best = f1
        for pos in range(order.shape[0]):
            order[pos] = new_order[pos]
            alloc[pos] = new_alloc[pos]
    return best
