"""The GA's decoder, compiled with numba: chromosome -> routes, recharge stops, end stations.

A chromosome has two layers over the n tasks (paper, Fig. 6): ``order`` (the visiting
sequence, a permutation) and ``alloc`` (for each position, the station whose drone
serves that task). Each drone serves its tasks in sequence order. Before flying to a
task the decoder checks that the drone can serve it and still reach the nearest
station within the sortie's endurance; if not it first lands at the station that adds
the least time, swaps the battery and flies on. The end stations of the drones that fly
are then assigned, optimally, as a permutation of their start stations (a linear
assignment problem, solved by the Hungarian method on the small flyer x station
matrix; a drone whose direct final leg would break the endurance gets there through its
nearest station), then improved on the true objective, makespan included, by exchanging
two drones' end stations. Plans that break a hard rule (a task no sortie can hold, fleet bounds)
get a large penalty so that the GA selects against them.

All of it runs in numba over a whole population at once; a decoded route can be read
back with :func:`decode_routes`.
"""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

#: The problem in the decoder's layout: ``(m+n, m+n)`` leg ``time`` and ``dist`` (stations
#: ``0..m-1``, task k is terminal ``m+k``), ``(n,)`` ``work``, the sortie ``endurance``,
#: the battery ``swap`` time, ``m`` stations, ``closed`` (every drone ends where it
#: started), the fleet bounds ``min_uavs``/``max_uavs``, the weights ``q`` (q1, q2, q3)
#: and the ``scales`` that divide them (1, D, T).
ProblemArrays = namedtuple("ProblemArrays", [
    "time", "dist", "work", "endurance", "swap", "m", "closed", "min_uavs", "max_uavs", "q",
    "scales"])

#: The drones' running state while a chromosome is decoded, per station: the terminal
#: each drone is at (``cur``), the flight time of its sortie so far (``sortie``), its
#: distance and total time so far, and whether a drone vacated the station (``vacant``:
#: only those can take a landing; idle drones stay parked).
Flight = namedtuple("Flight", ["cur", "sortie", "distance", "total", "vacant"])

#: Added to F for every violated hard rule.
PENALTY = 1e6

#: Up to this many flying drones the end exchange prices every pair of drones (O(k^2) per
#: exchange); above it only the pairs with the longest drone, the ones that can shorten
#: the makespan (O(k)), so that decoding a 100-drone plan stays cheap.
EXCHANGE_ALL_PAIRS = 24


@njit(cache=True)
def _hungarian(cost: np.ndarray) -> np.ndarray:
    """Row -> column of a minimum-cost perfect matching of a square matrix."""
    n = cost.shape[0]
    inf = 1e300
    u = np.zeros(n + 1)
    v = np.zeros(n + 1)
    p = np.zeros(n + 1, dtype=np.int64)  # p[j]: row matched to column j (1-based)
    way = np.zeros(n + 1, dtype=np.int64)
    for i in range(1, n + 1):
        p[0] = i
        j0 = 0
        minv = np.full(n + 1, inf)
        used = np.zeros(n + 1, dtype=np.bool_)
        while True:
            used[j0] = True
            i0 = p[j0]
            delta = inf
            j1 = 0
            for j in range(1, n + 1):
                if not used[j]:
                    cur = cost[i0 - 1, j - 1] - u[i0] - v[j]
                    if cur < minv[j]:
                        minv[j] = cur
                        way[j] = j0
                    if minv[j] < delta:
                        delta = minv[j]
                        j1 = j
            for j in range(n + 1):
                if used[j]:
                    u[p[j]] += delta
                    v[j] -= delta
                else:
                    minv[j] -= delta
            j0 = j1
            if p[j0] == 0:
                break
        while True:
            j1 = way[j0]
            p[j0] = p[j1]
            j0 = j1
            if j0 == 0:
                break
    match = np.empty(n, dtype=np.int64)
    for j in range(1, n + 1):
        match[p[j] - 1] = j - 1
    return match


@njit(cache=True)
def _nearest_vacant(time, node, vacant, m):
    """The vacant station nearest (in flight time) from ``node``."""
    best, best_s = 1e300, 0
    for s in range(m):
        if vacant[s] and time[node, s] < best:
            best, best_s = time[node, s], s
    return best_s


@njit(cache=True, inline="always")
def _finish(a, s, flight, stops, n_stops, problem):
    """Fly drone ``a`` to its end station ``s``, through its nearest vacant station if the
    direct leg would break the endurance (a recharge stop)."""
    time, dist = problem.time, problem.dist
    c = flight.cur[a]
    if flight.sortie[a] + time[c, s] <= problem.endurance:
        flight.distance[a] += dist[c, s]
        flight.total[a] += time[c, s]
    else:
        ns = _nearest_vacant(time, c, flight.vacant, problem.m)
        flight.distance[a] += dist[c, ns] + dist[ns, s]
        flight.total[a] += time[c, ns] + problem.swap + time[ns, s]
        stops[a, n_stops[a]] = ns
        n_stops[a] += 1


@njit(cache=True, inline="always")
def _final_leg(c, sortie, s, time, dist, vacant, endurance, swap, m):
    """Distance and time of the last leg from terminal ``c``, ``sortie`` into its sortie,
    to station ``s`` (through the nearest vacant station when the direct leg would break
    the endurance). Plain arrays: it is called for every pair of drones."""
    if sortie + time[c, s] <= endurance:
        return dist[c, s], time[c, s]
    ns = _nearest_vacant(time, c, vacant, m)
    return dist[c, ns] + dist[ns, s], time[c, ns] + swap + time[ns, s]


@njit(cache=True, inline="always")
def _leg_of(flyer, station, flight, problem):
    """:func:`_final_leg` of drone ``flyer`` to ``station``."""
    return _final_leg(flight.cur[flyer], flight.sortie[flyer], station, problem.time,
                      problem.dist, flight.vacant, problem.endurance, problem.swap, problem.m)


@njit(cache=True, inline="always")
def _longest3(total, flyers, ft, k):
    """The three longest totals with the final legs ``ft`` and the flyer indices of the
    first two, so that the max over the drones but one or two is O(1)."""
    t1, t2, t3 = -1.0, -1.0, -1.0
    i1, i2 = -1, -1
    for i in range(k):
        v = total[flyers[i]] + ft[i]
        if v > t1:
            t3, t2, i2, t1, i1 = t2, t1, i1, v, i
        elif v > t2:
            t3, t2, i2 = t2, v, i
        elif v > t3:
            t3 = v
    return t1, t2, t3, i1, i2


@njit(cache=True)
def _best_exchange(match, flyers, k, flight, problem, fd, longest):
    """The best improving exchange of two drones' end stations: its pair (-1 when none)
    and their new final legs' distances and times."""
    q, scales, total = problem.q, problem.scales, flight.total
    cur, sortie, vacant = flight.cur, flight.sortie, flight.vacant
    time, dist, endurance, swap, m = (problem.time, problem.dist, problem.endurance,
                                      problem.swap, problem.m)
    t1, t2, t3, i1, i2 = longest
    wd = q[1] / scales[1]
    wt = q[2] / scales[2]
    best, bi, bj = -1e-12 * (1.0 + wt * t1), -1, -1
    bdi, bti, bdj, btj = 0.0, 0.0, 0.0, 0.0
    all_pairs = k <= EXCHANGE_ALL_PAIRS
    for a in range(k if all_pairs else 1):
        i = a if all_pairs else i1
        for j in range(i + 1 if all_pairs else 0, k):
            if j == i:
                continue
            fi, fj = flyers[i], flyers[j]
            di, ti = _final_leg(cur[fi], sortie[fi], flyers[match[j]], time, dist, vacant,
                                endurance, swap, m)
            dj, tj = _final_leg(cur[fj], sortie[fj], flyers[match[i]], time, dist, vacant,
                                endurance, swap, m)
            if i != i1 and j != i1:
                other = t1
            elif i != i2 and j != i2:
                other = t2
            else:
                other = t3
            mx = max(other, total[flyers[i]] + ti, total[flyers[j]] + tj)
            gain = wd * (di + dj - fd[i] - fd[j]) + wt * (mx - t1)
            if gain < best:
                best, bi, bj = gain, i, j
                bdi, bti, bdj, btj = di, ti, dj, tj
    return bi, bj, bdi, bti, bdj, btj


@njit(cache=True)
def _exchange_ends(match, flyers, k, flight, problem):
    """Improve an end assignment on the true objective by exchanging two drones' ends.

    The assignment minimises a sum over the final legs, but F weighs the makespan, the
    longest drone's total: a swap that shortens the longest drone at some extra distance
    can pay. Takes the best exchange (distance term plus makespan term, exact) until
    none improves; ``match[i]`` is the flyer index drone ``flyers[i]`` ends at. With more
    than :data:`EXCHANGE_ALL_PAIRS` flyers only exchanges with the longest drone are tried.
    """
    if k < 2:
        return
    fd = np.empty(k)
    ft = np.empty(k)
    for i in range(k):
        fd[i], ft[i] = _leg_of(flyers[i], flyers[match[i]], flight, problem)
    for _ in range(4 * k):
        longest = _longest3(flight.total, flyers, ft, k)
        bi, bj, bdi, bti, bdj, btj = _best_exchange(match, flyers, k, flight, problem, fd,
                                                    longest)
        if bi < 0:
            return
        tmp = match[bi]
        match[bi] = match[bj]
        match[bj] = tmp
        fd[bi], ft[bi], fd[bj], ft[bj] = bdi, bti, bdj, btj


@njit(cache=True)
def _fly_tasks(order, alloc, flight, stops, n_stops, problem):
    """Fly every drone through its tasks, landing for a battery swap where the next task
    would break the endurance; return the penalty of the tasks no sortie can hold."""
    time, dist, work, m = problem.time, problem.dist, problem.work, problem.m
    endurance = problem.endurance
    cur, sortie, distance, total = flight.cur, flight.sortie, flight.distance, flight.total
    vacant = flight.vacant
    penalty = 0.0
    for pos in range(order.shape[0]):
        d = alloc[pos]
        task = m + order[pos]
        w = work[order[pos]]
        back = _nearest_vacant(time, task, vacant, m)
        if sortie[d] > 0.0 and (sortie[d] + time[cur[d], task] + w + time[task, back]
                                > endurance):
            best, best_s = 1e300, -1
            for s in range(m):
                if vacant[s] and sortie[d] + time[cur[d], s] <= endurance:
                    extra = time[cur[d], s] + time[s, task]
                    if extra < best:
                        best, best_s = extra, s
            if best_s < 0:
                penalty += PENALTY
            else:
                distance[d] += dist[cur[d], best_s]
                total[d] += time[cur[d], best_s] + problem.swap
                cur[d] = best_s
                sortie[d] = 0.0
                stops[d, n_stops[d]] = best_s
                n_stops[d] += 1
        if time[cur[d], task] + w + time[task, back] > endurance:
            penalty += PENALTY
        distance[d] += dist[cur[d], task]
        sortie[d] += time[cur[d], task] + w
        total[d] += time[cur[d], task] + w
        cur[d] = task
        stops[d, n_stops[d]] = task
        n_stops[d] += 1
    return penalty


@njit(cache=True)
def _end_costs(flyers, k, flight, problem):
    """Cost of ending flyer i at flyer j's station, directly or through its nearest
    station (then a little more, so that a direct leg wins a tie)."""
    time, dist, q, scales = problem.time, problem.dist, problem.q, problem.scales
    swap = problem.swap
    cost = np.empty((k, k))
    for i in range(k):
        a = flyers[i]
        c = flight.cur[a]
        for j in range(k):
            s = flyers[j]
            if flight.sortie[a] + time[c, s] <= problem.endurance:
                cost[i, j] = q[1] * dist[c, s] / scales[1] + q[2] * time[c, s] / scales[2]
            else:
                ns = _nearest_vacant(time, c, flight.vacant, problem.m)
                cost[i, j] = (q[1] * (dist[c, ns] + dist[ns, s]) / scales[1]
                              + q[2] * (time[c, ns] + swap + time[ns, s]) / scales[2]
                              + 1e-3)
    return cost


@njit(cache=True)
def _decode(order, alloc, problem, stops, n_stops, ends):
    """Decode one chromosome; fill ``stops``/``n_stops``/``ends`` per station; return F."""
    m, q, scales = problem.m, problem.q, problem.scales
    min_uavs, max_uavs = problem.min_uavs, problem.max_uavs
    flight = Flight(np.arange(m), np.zeros(m), np.zeros(m), np.zeros(m),
                    np.zeros(m, dtype=np.bool_))
    n_stops[:] = 0
    for pos in range(order.shape[0]):
        flight.vacant[alloc[pos]] = True
    penalty = _fly_tasks(order, alloc, flight, stops, n_stops, problem)
    flyers = np.empty(m, dtype=np.int64)
    k = np.int64(0)  # typed: a literal 0 would compile the callees twice
    for d in range(m):
        ends[d] = d
        if n_stops[d] > 0:
            flyers[k] = d
            k += 1
    if k < min_uavs or k > max_uavs:
        penalty += PENALTY * (max(min_uavs - k, 0) + max(k - max_uavs, 0))
    if problem.closed:
        for i in range(k):
            a = flyers[i]
            _finish(a, a, flight, stops, n_stops, problem)
    elif k > 0:
        match = _hungarian(_end_costs(flyers, k, flight, problem))
        _exchange_ends(match, flyers, k, flight, problem)
        for i in range(k):
            a = flyers[i]
            ends[a] = flyers[match[i]]
            _finish(a, ends[a], flight, stops, n_stops, problem)
    f2 = flight.distance.sum()
    f3 = flight.total.max()
    return (q[0] * k / scales[0] + q[1] * f2 / scales[1] + q[2] * f3 / scales[2] + penalty)


def decode_population(orders, allocs, problem):
    """F of every chromosome (rows of ``orders`` and ``allocs``) of ``problem``
    (:class:`ProblemArrays`)."""
    pop, n = orders.shape
    m = problem.m
    stops = np.empty((m, 2 * n + 2), dtype=np.int64)
    n_stops = np.zeros(m, dtype=np.int64)
    ends = np.zeros(m, dtype=np.int64)
    return decode_rows(orders, allocs, problem, stops, n_stops, ends)


def decode_plan(order, alloc, problem):
    """:func:`decode_one` from Python, through the population's kernel
    (:func:`decode_rows`, so that a run loads one compiled decoder, not two)."""
    n = order.shape[0]
    m = problem.m
    stops = np.full((m, 2 * n + 2), -1, dtype=np.int64)
    n_stops = np.zeros(m, dtype=np.int64)
    ends = np.zeros(m, dtype=np.int64)
    f = decode_rows(order.reshape(1, n), alloc.reshape(1, n), problem, stops, n_stops, ends)
    return f[0], stops, n_stops, ends


@njit(cache=True)
def decode_rows(orders, allocs, problem, stops, n_stops, ends):
    """F of every chromosome (rows of ``orders`` and ``allocs``); ``stops`` ``(m, 2n+2)``,
    ``n_stops`` and ``ends`` ``(m,)`` are left holding the last row's routes (as
    :func:`decode_one` returns them)."""
    out = np.empty(orders.shape[0])
    for p in range(orders.shape[0]):
        out[p] = _decode(orders[p], allocs[p], problem, stops, n_stops, ends)
    return out


@njit(cache=True)
def decode_one(order, alloc, problem):
    """F, stops (m, 2n+2), stop counts and end station per station of one chromosome."""
    n = order.shape[0]
    m = problem.m
    stops = np.full((m, 2 * n + 2), -1, dtype=np.int64)
    n_stops = np.zeros(m, dtype=np.int64)
    ends = np.zeros(m, dtype=np.int64)
    f = _decode(order, alloc, problem, stops, n_stops, ends)
    return f, stops, n_stops, ends
