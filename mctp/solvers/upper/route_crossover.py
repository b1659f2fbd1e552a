"""A route-preserving crossover for the GA at city scale (issue 11): route exchange.

The paper's operators (partially matched crossover on the visiting order, two-point
crossover on the allocation) cut both layers at random positions. Once the memetic
search has written each chromosome back as its drones' routes one after another, two
parents' route boundaries no longer line up, and a child mixes pieces of dozens of
routes: at 200 tasks crossover children start at F 9-18 while the population sits near
F 4.2-4.6, and the offspring descents that repair them took 85% of the GA's time.

Route exchange (after selective route exchange, SREX, of Nagata and Kobayashi, and the
route-based crossovers of the VRP literature) keeps routes whole: the child is parent
A with the routes of a few of parent B's drones put in place of A's routes on those
drones (drones whose stations lie near each other, so that the routes exchanged cover
one part of the city). The tasks this leaves unserved, those A's replaced routes held
that B's imported routes do not, are inserted one at a time at their cheapest place
next to one of their granular neighbours (:func:`~.local_search.granular_neighbours`),
priced on distance and time with the local search's weights. The child is therefore
A's plan changed in one region and starts near its parents, and its descent is short.

Deterministic given its arguments (the drones to import are chosen by the caller).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def route_exchange(order_a, alloc_a, order_b, alloc_b, take, time, dist, work, m, wd, wt, NB):
    """The child of parents A and B that takes B's routes on the drones ``take``.

    Parameters
    ----------
    order_a, alloc_a, order_b, alloc_b
        The parents' chromosomes (int64, length n; :mod:`.decoder`).
    take
        ``(m,)`` bool: the drones whose routes come from B (every other drone keeps A's
        route, without the tasks B's imported routes serve).
    time, dist
        ``(m+n, m+n)`` leg times and distances (stations first).
    work
        ``(n,)`` work time of each task.
    m
        Number of stations (= drones).
    wd, wt
        Weights of a unit of distance and of time in an insertion's price.
    NB
        ``(n, k)`` granular neighbours (terminals) of each task.

    Returns
    -------
    order, alloc : numpy.ndarray
        The child's chromosome, each drone's tasks in route order, drones in increasing
        index.
    """
    n = order_a.shape[0]
    size = m + n
    nxt = np.full(size, -1, dtype=np.int64)  # successor in its route (-1: the end)
    prv = np.full(size, -1, dtype=np.int64)
    rt = np.full(size, -1, dtype=np.int64)  # route of a placed terminal (-1: unplaced)
    last = np.arange(m)  # each route's last terminal (its station when empty)
    for d in range(m):
        rt[d] = d
    # B's routes on the drones taken
    for pos in range(n):
        d = alloc_b[pos]
        if take[d]:
            x = m + order_b[pos]
            prv[x] = last[d]
            nxt[last[d]] = x
            last[d] = x
            rt[x] = d
    # A's routes elsewhere, without the tasks already placed; A's tasks on the drones
    # taken wait for insertion, in A's order
    wait = np.empty(n, dtype=np.int64)
    n_wait = 0
    for pos in range(n):
        d = alloc_a[pos]
        x = m + order_a[pos]
        if rt[x] >= 0:
            continue
        if take[d]:
            wait[n_wait] = x
            n_wait += 1
        else:
            prv[x] = last[d]
            nxt[last[d]] = x
            last[d] = x
            rt[x] = d
    for w in range(n_wait):
        x = wait[w]
        wx = work[x - m]
        best, bu = 1e300, np.int64(-1)
        for t in range(NB.shape[1]):
            v = NB[x - m, t]
            if v < m or rt[v] < 0:
                continue
            # between v's predecessor and v, or between v and its successor (the route's
            # end priced as a return to its station)
            for side in range(2):
                u = prv[v] if side == 0 else v
                s = v if side == 0 else nxt[v]
                e = rt[v] if s < 0 else s
                c = (wd * (dist[u, x] + dist[x, e] - dist[u, e])
                     + wt * (time[u, x] + wx + time[x, e] - time[u, e]))
                if c < best:
                    best, bu = c, u
        if bu < 0:
            # no neighbour placed yet: first in the route of the nearest flying station
            # (any station when none flies)
            for d in range(m):
                if last[d] == d:
                    continue
                c = wd * (dist[d, x] + dist[x, d]) + wt * (time[d, x] + wx + time[x, d])
                if c < best:
                    best, bu = c, d
            if bu < 0:
                for d in range(m):
                    c = wd * (dist[d, x] + dist[x, d]) + wt * (time[d, x] + wx + time[x, d])
                    if c < best:
                        best, bu = c, d
        s = nxt[bu]
        nxt[bu] = x
        prv[x] = bu
        nxt[x] = s
        if s >= 0:
            prv[s] = x
        else:
            last[rt[bu]] = x
        rt[x] = rt[bu]
    order = np.empty(n, dtype=np.int64)
    alloc = np.empty(n, dtype=np.int64)
    pos = 0
    for d in range(m):
        x = nxt[d]
        while x >= 0:
            order[pos] = x - m
            alloc[pos] = d
            pos += 1
            x = nxt[x]
    return order, alloc
