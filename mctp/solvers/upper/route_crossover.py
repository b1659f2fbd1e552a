"""A route-preserving crossover for the GA at city scale: route exchange.

The paper's operators (partially matched crossover on the visiting order, two-point
crossover on the allocation) cut both layers at random positions. Once the memetic
search has written each chromosome back as its drones' routes one after another, two
parents' route boundaries no longer line up, and a child mixes pieces of dozens of
routes: at a few hundred tasks it starts far worse than its parents, and the offspring
descents that repair such children take most of the GA's time.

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

from collections import namedtuple

import numpy as np
from numba import njit

#: A child under construction, as linked routes over the terminals (int64 arrays):
#: ``nxt``/``prv`` each placed terminal's successor and predecessor in its route (-1: the
#: end / none), ``route`` the route of a placed terminal (-1: unplaced), ``last`` each
#: route's last terminal (its station when empty).
Links = namedtuple("Links", ["nxt", "prv", "route", "last"])


@njit(cache=True)
def _new_links(m, n):
    """Every route empty, no task placed."""
    size = m + n
    links = Links(np.full(size, -1, dtype=np.int64), np.full(size, -1, dtype=np.int64),
                  np.full(size, -1, dtype=np.int64), np.arange(m))
    for d in range(m):
        links.route[d] = d
    return links


@njit(cache=True, inline="always")
def _append(links, x, d):
    """Terminal ``x`` at the end of route ``d``."""
    links.prv[x] = links.last[d]
    links.nxt[links.last[d]] = x
    links.last[d] = x
    links.route[x] = d


@njit(cache=True)
def _merge(parent_a, parent_b, take, m, links, wait):
    """B's routes on the drones taken, then A's routes elsewhere without the tasks already
    placed; A's tasks on the drones taken go to ``wait``, in A's order. Their count."""
    order_a, alloc_a = parent_a
    order_b, alloc_b = parent_b
    n = order_a.shape[0]
    for pos in range(n):
        d = alloc_b[pos]
        if take[d]:
            _append(links, m + order_b[pos], d)
    n_wait = 0
    for pos in range(n):
        d = alloc_a[pos]
        x = m + order_a[pos]
        if links.route[x] >= 0:
            continue
        if take[d]:
            wait[n_wait] = x
            n_wait += 1
        else:
            _append(links, x, d)
    return n_wait


@njit(cache=True, inline="always")
def _cheapest_place(x, legs, wd, wt, near, links):
    """The placed terminal after which task terminal ``x`` is cheapest: next to one of its
    neighbours ``near`` (a route's end priced as a return to its station), else first in
    the route of the nearest flying station (any station when none flies)."""
    time, dist, m = legs.time, legs.dist, legs.m
    nxt, prv, rt, last = links.nxt, links.prv, links.route, links.last
    wx = legs.work[x - m]
    best, bu = 1e300, np.int64(-1)
    for t in range(near.shape[1]):
        v = near[x - m, t]
        if v < m or rt[v] < 0:
            continue
        # between v's predecessor and v, or between v and its successor
        for side in range(2):
            u = prv[v] if side == 0 else v
            s = v if side == 0 else nxt[v]
            e = rt[v] if s < 0 else s
            c = (wd * (dist[u, x] + dist[x, e] - dist[u, e])
                 + wt * (time[u, x] + wx + time[x, e] - time[u, e]))
            if c < best:
                best, bu = c, u
    if bu < 0:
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
    return bu


@njit(cache=True, inline="always")
def _insert_after(links, x, u):
    """Terminal ``x`` right after the placed terminal ``u``, in ``u``'s route."""
    nxt, prv, rt = links.nxt, links.prv, links.route
    s = nxt[u]
    nxt[u] = x
    prv[x] = u
    nxt[x] = s
    if s >= 0:
        prv[s] = x
    else:
        links.last[rt[u]] = x
    rt[x] = rt[u]


@njit(cache=True)
def _chromosome(nxt, m, n):
    """The routes read out as a chromosome, drones in increasing index."""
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


@njit(cache=True)
def route_exchange(parent_a, parent_b, take, legs, wd, wt, near):
    """The child of parents A and B that takes B's routes on the drones ``take``.

    Parameters
    ----------
    parent_a, parent_b
        The parents' chromosomes ``(order, alloc)`` (int64, length n; :mod:`.decoder`).
    take
        ``(m,)`` bool: the drones whose routes come from B (every other drone keeps A's
        route, without the tasks B's imported routes serve).
    legs
        The leg times, distances and task work
        (:class:`~mctp.solvers.upper.local_search.Legs`).
    wd, wt
        Weights of a unit of distance and of time in an insertion's price.
    near
        ``(n, k)`` granular neighbours (terminals) of each task.

    Returns
    -------
    order, alloc : numpy.ndarray
        The child's chromosome, each drone's tasks in route order, drones in increasing
        index.
    """
    m, n = legs.m, parent_a[0].shape[0]
    links = _new_links(m, n)
    wait = np.empty(n, dtype=np.int64)
    n_wait = _merge(parent_a, parent_b, take, m, links, wait)
    for w in range(n_wait):
        x = wait[w]
        _insert_after(links, x, _cheapest_place(x, legs, wd, wt, near, links))
    return _chromosome(links.nxt, m, n)
