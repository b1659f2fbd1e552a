"""The numba local search of the GA's memetic step against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mctp.solvers.upper.decoder import ProblemArrays
from mctp.solvers.upper.local_search import (
    FleetRules,
    Legs,
    Neighbours,
    Weights,
    fleet_local_search,
    granular_neighbours,
    improve_chromosome,
    improve_routes,
    iterated_local_search,
    station_neighbours,
)


def _instance(seed: int, m: int, n: int, symmetric: bool):
    """Random stations + tasks in the plane; asymmetric times when not ``symmetric``."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(0, 100, (m + n, 2))
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    if symmetric:
        time = dist / 10.0
    else:
        time = dist / rng.uniform(5, 15, (m + n, m + n))
        dist = dist * rng.uniform(1.0, 1.3, (m + n, m + n))
        np.fill_diagonal(dist, 0.0)
    work = rng.uniform(0, 5, n)
    return dist, time, work


def _objective(order, alloc, time, dist, work, ends, m, wd, wt, closed):
    """The local objective recomputed from scratch from a chromosome."""
    dists, times = np.zeros(m), np.zeros(m)
    for d in range(m):
        tasks = [m + int(order[p]) for p in range(len(order)) if alloc[p] == d]
        if not tasks:
            continue
        nodes = [d, *tasks, d if closed else int(ends[d])]
        legs = list(itertools.pairwise(nodes))
        dists[d] = sum(dist[a, b] for a, b in legs)
        times[d] = sum(time[a, b] for a, b in legs) + sum(work[t - m] for t in tasks)
    return wd * dists.sum() + wt * times.max()


def _held_karp(cost: np.ndarray) -> float:
    """Optimal closed tour from node 0 through all others (dynamic programming)."""
    k = cost.shape[0] - 1
    best = np.full((1 << k, k), np.inf)
    for j in range(k):
        best[1 << j, j] = cost[0, j + 1]
    for mask in range(1, 1 << k):
        for j in range(k):
            here = best[mask, j]
            if not np.isfinite(here) or not mask >> j & 1:
                continue
            for nxt in range(k):
                if not mask >> nxt & 1:
                    to = mask | 1 << nxt
                    val = here + cost[j + 1, nxt + 1]
                    if val < best[to, nxt]:
                        best[to, nxt] = val
    full = (1 << k) - 1
    return float(min(best[full, j] + cost[j + 1, 0] for j in range(k)))


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 10**6), m=st.integers(1, 4), n=st.integers(1, 12),
       closed=st.booleans(), symmetric=st.booleans(), allow_new=st.booleans(),
       weights=st.sampled_from([(1.0, 0.0), (0.0, 1.0), (0.3, 0.7)]))
def test_every_move_keeps_a_valid_chromosome_and_never_worsens(seed, m, n, closed, symmetric,
                                                               allow_new, weights):
    """One move at a time: valid chromosome, objective never up, value equals a recount."""
    dist, time, work = _instance(seed, m, n, symmetric)
    rng = np.random.default_rng(seed + 1)
    order = rng.permutation(n).astype(np.int64)
    alloc = rng.integers(0, m, n).astype(np.int64)
    ends = rng.permutation(m).astype(np.int64)
    wd, wt = weights
    flying = set(alloc.tolist())
    value = _objective(order, alloc, time, dist, work, ends, m, wd, wt, closed)
    for _ in range(300):
        before = (order.copy(), alloc.copy())
        got = improve_routes(order, alloc, Legs(time, dist, work, m), ends, wd, wt, closed, 1,
                             allow_new)
        assert sorted(order.tolist()) == list(range(n))
        assert ((alloc >= 0) & (alloc < m)).all()
        now = set(alloc.tolist())
        assert flying <= now if allow_new else now == flying
        recount = _objective(order, alloc, time, dist, work, ends, m, wd, wt, closed)
        assert got == pytest.approx(recount, rel=1e-9, abs=1e-9)
        assert recount <= value + 1e-9 * (1 + value)
        value, flying = recount, now
        if (order == before[0]).all() and (alloc == before[1]).all():
            break
    else:
        pytest.fail("no local optimum after 300 moves")


def _routes(order, alloc, m):
    """Each drone's task terminals in route order."""
    return [[m + int(order[p]) for p in range(len(order)) if alloc[p] == d] for d in range(m)]


def _routes_objective(routes, time, dist, work, ends, m, wd, wt, closed):
    """The local objective of explicit routes."""
    order = np.array([t - m for r in routes for t in r], dtype=np.int64)
    alloc = np.array([d for d, r in enumerate(routes) for _ in r], dtype=np.int64)
    return _objective(order, alloc, time, dist, work, ends, m, wd, wt, closed)


def _neighbours(routes):
    """Every 2-opt, Or-opt (1-3, either way), swap and 2-opt* neighbour that keeps the fleet."""
    m = len(routes)
    for d, r in enumerate(routes):
        for i in range(len(r)):
            for j in range(i + 1, len(r)):
                yield [*routes[:d], r[:i] + r[i:j + 1][::-1] + r[j + 1:], *routes[d + 1:]]
    for d, r in enumerate(routes):
        for i in range(len(r)):
            for seg_len in (1, 2, 3):
                seg = r[i:i + seg_len]
                if len(seg) < seg_len:
                    continue
                rest = r[:i] + r[i + seg_len:]
                for e in range(m):
                    if e != d and (not routes[e] or not rest):
                        continue
                    target = rest if e == d else routes[e]
                    for p in range(len(target) + 1):
                        for piece in (seg, seg[::-1]):
                            new = [list(x) for x in routes]
                            new[d] = rest
                            new[e] = target[:p] + piece + target[p:]
                            yield new
    for d in range(m):
        for e in range(m):
            if d == e or not routes[d] or not routes[e]:
                continue
            a, b = routes[d], routes[e]
            for i in range(len(a)):
                for j in range(len(b)):
                    new = [list(x) for x in routes]
                    new[d][i], new[e][j] = b[j], a[i]
                    yield new
            for i in range(len(a) + 1):
                for j in range(len(b) + 1):
                    for one, two in ((a[:i] + b[j:], b[:j] + a[i:]),
                                     (a[:i] + b[:j][::-1], a[i:][::-1] + b[j:])):
                        if one and two:
                            new = [list(x) for x in routes]
                            new[d], new[e] = one, two
                            yield new


@settings(max_examples=300, deadline=None)
@given(seed=st.integers(0, 10**6), m=st.integers(1, 3), n=st.integers(2, 9),
       closed=st.booleans(), weights=st.sampled_from([(1.0, 0.0), (0.0, 1.0), (0.5, 0.5)]))
def test_descent_ends_in_a_local_optimum_of_every_neighbourhood(seed, m, n, closed, weights):
    """After the descent no 2-opt, Or-opt, swap or 2-opt* move (enumerated) improves."""
    dist, time, work = _instance(seed, m, n, symmetric=False)
    rng = np.random.default_rng(seed + 2)
    order = rng.permutation(n).astype(np.int64)
    alloc = rng.integers(0, m, n).astype(np.int64)
    ends = rng.permutation(m).astype(np.int64)
    wd, wt = weights
    got = improve_routes(order, alloc, Legs(time, dist, work, m), ends, wd, wt, closed, 10**9,
                         False)
    best = min(_routes_objective(r, time, dist, work, ends, m, wd, wt, closed)
               for r in _neighbours(_routes(order, alloc, m)))
    assert best >= got - 1e-9 * (1 + got)


@pytest.mark.parametrize("seed", range(4))
def test_full_descent_and_ils_match_a_recount(seed):
    """The full descent and the ILS return the recomputed objective and never worsen."""
    m, n = 3, 20
    dist, time, work = _instance(seed, m, n, symmetric=False)
    rng = np.random.default_rng(seed)
    order = rng.permutation(n).astype(np.int64)
    alloc = rng.integers(0, m, n).astype(np.int64)
    ends = np.array([1, 2, 0], dtype=np.int64)
    start = _objective(order, alloc, time, dist, work, ends, m, 0.2, 1.0, False)
    got = improve_routes(order, alloc, Legs(time, dist, work, m), ends, 0.2, 1.0, False, 10**9,
                         False)
    local = _objective(order, alloc, time, dist, work, ends, m, 0.2, 1.0, False)
    assert got == pytest.approx(local, rel=1e-9) and local <= start
    got = iterated_local_search(order, alloc, Legs(time, dist, work, m), ends, 0.2, 1.0, False,
                                50, seed, False)
    assert got == pytest.approx(_objective(order, alloc, time, dist, work, ends, m, 0.2, 1.0,
                                           False), rel=1e-9)
    assert got <= local + 1e-9


@pytest.mark.parametrize("seed", range(5))
def test_single_drone_descent_is_near_the_optimal_tour(seed):
    """On 12 tasks and one drone, 2-opt + Or-opt lands within 3 % of Held-Karp's optimum."""
    dist, time, work = _instance(100 + seed, 1, 12, symmetric=True)
    optimum = _held_karp(dist)
    rng = np.random.default_rng(seed)
    gaps = []
    for _ in range(5):
        order = rng.permutation(12).astype(np.int64)
        alloc = np.zeros(12, dtype=np.int64)
        got = improve_routes(order, alloc, Legs(time, dist, work, 1), np.zeros(1, dtype=np.int64),
                             1.0, 0.0, True, 10**9, False)
        assert got >= optimum - 1e-9
        gaps.append(got / optimum - 1.0)
    # seen: all 25 descents here end exactly optimal; over 200 other random 12-task
    # instances 91 % do, mean gap 0.16 %, worst 6.4 % (a single descent, no ILS)
    assert max(gaps) <= 0.03
    assert min(gaps) <= 1e-9
    order = rng.permutation(12).astype(np.int64)
    got = iterated_local_search(order, np.zeros(12, dtype=np.int64), Legs(time, dist, work, 1),
                                np.zeros(1, dtype=np.int64), 1.0, 0.0, True, 100, seed, False)
    assert got == pytest.approx(optimum, rel=1e-9)


def test_min_max_balances_two_drones():
    """With the max term only, tasks move off the longest route until the two balance."""
    rng = np.random.default_rng(3)
    xy = np.vstack([[50.0, 50.0], [50.0, 50.0], rng.uniform(0, 100, (16, 2))])
    dist = np.linalg.norm(xy[:, None] - xy[None], axis=2)
    order = np.arange(16, dtype=np.int64)
    alloc = np.r_[np.zeros(15), 1].astype(np.int64)  # drone 1 has a single task
    ends = np.arange(2, dtype=np.int64)
    before = _objective(order, alloc, dist, dist, np.zeros(16), ends, 2, 0.0, 1.0, True)
    got = iterated_local_search(order, alloc, Legs(dist, dist, np.zeros(16), 2), ends, 0.0, 1.0,
                                True, 200, 1, False)
    lengths = []
    for d in range(2):
        nodes = [d, *(2 + order[alloc == d]), d]
        lengths.append(sum(dist[a, b] for a, b in itertools.pairwise(nodes)))
    assert got == pytest.approx(max(lengths))
    assert got < 0.75 * before
    assert min(lengths) > 0.8 * max(lengths)


def test_improve_chromosome_never_worsens_the_decoded_objective():
    """The GA entry point keeps a chromosome whose decoded F is no worse than the input's."""
    from mctp.solvers.upper.decoder import decode_one

    m, n = 3, 15
    dist, time, work = _instance(7, m, n, symmetric=False)
    q = np.array([0.05, 1.0, 1.0])
    scales = np.array([1.0, 500.0, 50.0])
    rng = np.random.default_rng(7)
    for endurance in (1e300, 60.0):
        for it in (0, 20):
            order = rng.permutation(n).astype(np.int64)
            alloc = rng.integers(0, m, n).astype(np.int64)
            args = ProblemArrays(time, dist, work, endurance, 5.0, m, False, 1, m, q, scales)
            f0 = decode_one(order, alloc, args)[0]
            nb = granular_neighbours(time, m, 5)
            sn = station_neighbours(time, m, 2)
            got = improve_chromosome(order, alloc, args, it, 1, Neighbours(nb, sn), it > 0)
            assert sorted(order.tolist()) == list(range(n))
            assert got == pytest.approx(decode_one(order, alloc, args)[0])
            assert got <= f0


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10**6), m=st.integers(2, 5), n=st.integers(8, 30),
       k=st.integers(2, 5), ks=st.integers(1, 3), iterations=st.sampled_from([0, 8]),
       weights=st.sampled_from([(1.0, 0.0), (0.0, 1.0), (0.3, 0.7)]))
def test_granular_search_matches_a_recount_and_never_worsens(seed, m, n, k, ks, iterations,
                                                             weights):
    """On granular neighbourhoods (k nearest tasks, ks nearest stations: the granular
    2-opt* and the don't-look marks on) the GA's search keeps a valid chromosome and the
    fleet bounds, returns the recomputed objective and never worsens it."""
    dist, time, work = _instance(seed, m, n, symmetric=False)
    rng = np.random.default_rng(seed + 3)
    order = rng.permutation(n).astype(np.int64)
    alloc = rng.integers(0, m, n).astype(np.int64)
    ends = rng.permutation(m).astype(np.int64)
    wd, wt = weights
    wq, lo, hi = 0.05, 1, m

    def full(o, a):
        return _objective(o, a, time, dist, work, ends, m, wd, wt, False) + \
            wq * len(set(a.tolist()))

    start = full(order, alloc)
    nb = granular_neighbours(time, m, k)
    assert nb.shape[1] < n - 1  # granular
    got = fleet_local_search(order, alloc, Legs(time, dist, work, m), ends, False,
                             Weights(wd, wt, wq), FleetRules(lo, hi, False, True, True),
                             Neighbours(nb, station_neighbours(time, m, ks)), iterations, seed)
    assert sorted(order.tolist()) == list(range(n))
    assert lo <= len(set(alloc.tolist())) <= hi
    assert got == pytest.approx(full(order, alloc), rel=1e-9, abs=1e-9)
    assert got <= start + 1e-9 * (1 + start)


def test_station_neighbours_are_the_nearest_stations():
    """The nearest stations of each task by mean time both ways; all of them when k >= m."""
    dist, time, work = _instance(3, 6, 10, symmetric=False)
    sn = station_neighbours(time, 6, 2)
    mean = time[6:, :6] + time[:6, 6:].T
    for task in range(10):
        assert sorted(sn[task].tolist()) == sorted(np.argsort(mean[task])[:2].tolist())
    assert (station_neighbours(time, 6, 9) == np.arange(6)).all()


@pytest.mark.parametrize(("seed", "iterations", "endurance", "sha", "f"), [
    (5, 3, 1e300, "0a2aaed6cdc7d7e8", 1.1196622257118332),
    (6, 0, 120.0, "8f6f0f38348c1608", 1.1552546273773057),
])
def test_improve_chromosome_gives_the_recorded_result(seed, iterations, endurance, sha, f):
    """A granular search at 150 tasks (ILS and a descent, with recharging) gives to the
    bit the chromosome and F recorded before the search's speed-ups (issue 11: the
    kernel's changes must not change a move, a choice or a random draw)."""
    import hashlib

    m, n = 12, 150
    dist, time, work = _instance(seed, m, n, symmetric=False)
    rng = np.random.default_rng(seed)
    order = rng.permutation(n).astype(np.int64)
    alloc = rng.integers(0, m, n).astype(np.int64)
    q, scales = np.array([0.05, 1.0, 1.0]), np.array([1.0, 3000.0, 300.0])
    args = ProblemArrays(time, dist, work, endurance, 5.0, m, False, 1, m, q, scales)
    got = improve_chromosome(order, alloc, args, iterations, seed,
                             Neighbours(granular_neighbours(time, m, 12),
                                        station_neighbours(time, m, 6)), True)
    assert hashlib.sha256(order.tobytes() + alloc.tobytes()).hexdigest()[:16] == sha
    assert got == f
