"""The iterated local search's random kicks, on a splitmix64 generator of its own (the
same seed gives the same kicks anywhere)."""

from __future__ import annotations

import numpy as np
from numba import njit

from mctp.solvers.upper.local_search.marks import stamp, stamp_all
from mctp.solvers.upper.local_search.state import move_segment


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
def new_rng(seed):
    """A generator state seeded with ``seed``."""
    rng = np.empty(1, dtype=np.uint64)
    rng[0] = np.uint64(seed)
    return rng


@njit(cache=True)
def _double_bridge(stops, n_tasks, r, buf, rng):
    """A B C D -> A C B D on the tasks of route r (B, C non-empty, at most ~K/3 long)."""
    R = stops
    k = n_tasks[r]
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
def _pick(n_tasks, m, rng, min_tasks, other, allow_new):
    """A random route other than ``other`` with at least ``min_tasks`` tasks (or idle,
    when ``allow_new``); -1 when there is none."""
    count = np.int64(0)
    for d in range(m):
        if d != other and (n_tasks[d] >= min_tasks or allow_new):
            count += 1
    if count == 0:
        return np.int64(-1)
    pick = _rand_int(rng, count)
    for d in range(m):
        if d != other and (n_tasks[d] >= min_tasks or allow_new):
            if pick == 0:
                return np.int64(d)
            pick -= 1
    return np.int64(-1)


@njit(cache=True)
def _relocate(stops, n_tasks, m, allow_new, buf, rng, marks):
    """Move a random segment of 1-3 tasks to a random place of another route, never
    emptying its route; whether there was one to move."""
    K = n_tasks
    r1 = _pick(K, m, rng, np.int64(2), np.int64(-1), np.bool_(False))
    if r1 < 0:
        return False
    r2 = _pick(K, m, rng, np.int64(1), r1, allow_new)
    if r2 < 0:
        return False
    L = 1 + _rand_int(rng, min(3, K[r1] - 1))
    i = 1 + _rand_int(rng, K[r1] - L + 1)
    p = _rand_int(rng, K[r2] + 1)
    if K[r2] == 0:
        stamp_all(marks)
    stamp(marks, r1)
    stamp(marks, r2)
    move_segment(stops, K, r1, i, L, r2, p, _rand_unit(rng) < 0.5, buf)
    return True


@njit(cache=True)
def perturb(state, m, allow_new, buf, rng, marks):
    """Random kick: a double bridge inside a route (of 4 tasks or more; half the time
    when several drones fly) or two segments moved to other routes."""
    K = state.n_tasks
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
                    _double_bridge(state.stops, K, d, buf, rng)
                    stamp(marks, d)
                    return
                pick -= 1
    for _ in range(2):
        if not _relocate(state.stops, K, m, allow_new, buf, rng, marks):
            return
