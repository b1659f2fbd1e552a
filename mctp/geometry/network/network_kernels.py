"""Compiled steps of the control network's build (numba): sector choice, pair dedupe, CSR.

The network's candidate links come from KD-tree queries (scipy); what follows them was
numpy sorting and ``np.unique`` over tens of millions of pairs on a large city. These
kernels do the same in one pass each, with the same results:

- :func:`query_pairs`: the nearest and sector pairs of rows that share KD-tree queries
  (rows at the same position), the sector choice made once per query;
- :func:`sector_pairs`: per row of a nearest-neighbour query, the first (nearest)
  valid column in each angular sector (the one-row-one-query path);
- :func:`unique_pairs`: the distinct undirected pairs ``i < j`` of a list of pairs, in
  lexicographic order (two stable counting sorts of packed keys);
- :func:`pairs_to_csr`: both directions of the undirected pairs as CSR rows with sorted
  columns (row ``r``: the ``i`` of pairs ``(i, r)``, then the ``j`` of pairs ``(r, j)``);
- :func:`csr_link_costs`: the links' lengths and minimum flight times, by row ranges.

All hold no GIL, so the build runs them on its threads.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def sector_pairs(xy, rows, targets, dist, hit, sectors):
    """Per row, the first valid query column in each angular sector: ``(row, target)``.

    ``dist, hit`` are a KD-tree query's ``(r, k)`` results for the points ``xy[rows]``
    over ``xy[targets]`` (nearest first; ``hit == len(targets)`` where none). A column is
    valid when finite and farther than 1e-9; its sector is ``floor((atan2(dy, dx) + pi)
    / (2 pi) * sectors)`` (at most ``sectors - 1``) of its offset ``(dx, dy)``, the same
    arithmetic as the tests' numpy reference build.
    """
    r, k = dist.shape
    out_a = np.empty(r * min(k, sectors), dtype=np.int32)
    out_b = np.empty(r * min(k, sectors), dtype=np.int32)
    seen = np.zeros(sectors, dtype=np.bool_)
    picks = np.empty(max(min(k, sectors), 1), dtype=np.int64)
    n = 0
    for i in range(r):
        src = rows[i]
        found = _sector_picks(xy, src, targets, dist[i], hit[i], sectors, seen, picks)
        for f in range(found):
            out_a[n] = src
            out_b[n] = targets[picks[f]]
            n += 1
    return out_a[:n], out_b[:n]


@njit(cache=True, nogil=True, inline="always")
def _sector_picks(xy, src, targets, dist_row, hit_row, sectors, seen, picks_row):
    """Into ``picks_row``, the hit index of the first valid column of each angular sector
    around ``xy[src]`` (the :func:`sector_pairs` rule), nearest first; returns how many."""
    seen[:] = False
    found = 0
    two_pi = 2 * np.pi
    for c in range(dist_row.shape[0]):
        if found == sectors:
            break
        d = dist_row[c]
        if not (np.isfinite(d) and d > 1e-9):
            continue
        other = targets[hit_row[c]]
        dx = xy[other, 0] - xy[src, 0]
        dy = xy[other, 1] - xy[src, 1]
        s = int((np.arctan2(dy, dx) + np.pi) / two_pi * sectors)
        s = min(s, sectors - 1)
        if not seen[s]:
            seen[s] = True
            picks_row[found] = hit_row[c]
            found += 1
    return found


@njit(cache=True, nogil=True)
def unique_pairs(a, b, n):
    """The distinct pairs ``(min, max)`` of ``a[e], b[e]`` without loops, sorted.

    Returns ``(i, j)`` int64 arrays with ``i < j``, in lexicographic order (what
    ``np.unique`` of the keys ``i * n + j`` gives): the keys ``i << 32 | j`` counting-
    sorted twice (by ``j``, then stably by ``i``), then equal neighbours dropped;
    O(m + n), no comparison sort.
    """
    m = a.shape[0]
    count = np.zeros(n + 1, dtype=np.int64)
    kept = 0
    for e in range(m):
        if a[e] != b[e]:
            count[max(a[e], b[e]) + 1] += 1
            kept += 1
    for v in range(n):
        count[v + 1] += count[v]
    by_hi = np.empty(kept, dtype=np.int64)  # keys ordered by their larger end
    for e in range(m):
        x, y = a[e], b[e]
        if x != y:
            hi = max(x, y)
            by_hi[count[hi]] = (np.int64(min(x, y)) << 32) | hi
            count[hi] += 1
    count[:] = 0
    for q in range(kept):
        count[(by_hi[q] >> 32) + 1] += 1
    for v in range(n):
        count[v + 1] += count[v]
    keys = np.empty(kept, dtype=np.int64)  # then stably by the smaller end
    for q in range(kept):
        key = by_hi[q]
        lo = key >> 32
        keys[count[lo]] = key
        count[lo] += 1
    out_i = np.empty(kept, dtype=np.int64)
    out_j = np.empty(kept, dtype=np.int64)
    low_bits = (np.int64(1) << 32) - 1
    found = 0
    last = -1
    for q in range(kept):
        key = keys[q]
        if key != last:
            out_i[found] = key >> 32
            out_j[found] = key & low_bits
            found += 1
            last = key
    return out_i[:found], out_j[:found]


@njit(cache=True, nogil=True)
def pairs_to_csr(pi, pj, n):
    """CSR ``indptr, indices`` of both directions of the sorted undirected pairs.

    ``pi < pj`` and the pairs in lexicographic order (:func:`unique_pairs`); each row's
    columns come out sorted: the smaller neighbours (pairs ``(i, r)``, by ``i``), then the
    larger ones (pairs ``(r, j)``, by ``j``).
    """
    m = pi.shape[0]
    indptr = np.zeros(n + 1, dtype=np.int64)
    for e in range(m):
        indptr[pi[e] + 1] += 1
        indptr[pj[e] + 1] += 1
    for v in range(n):
        indptr[v + 1] += indptr[v]
    fill = indptr[:-1].copy()
    indices = np.empty(2 * m, dtype=np.int32)
    for e in range(m):
        r = pj[e]
        indices[fill[r]] = pi[e]
        fill[r] += 1
    for e in range(m):
        r = pi[e]
        indices[fill[r]] = pj[e]
        fill[r] += 1
    return indptr, indices


@njit(cache=True, nogil=True)
def csr_link_costs(nodes, indptr, indices, v_horizontal, v_up, v_down, r0, r1, length, times):
    """Length and minimum flight time of the directed CSR links of rows ``r0 .. r1 - 1``,
    written into ``length`` and ``times`` (a thread each over disjoint rows).

    The arithmetic of the tests' numpy reference build: ``sqrt((dx^2 + dy^2) + dz^2)`` and
    ``max(hypot(dx, dy) / v_h, dz / v_up if dz > 0 else -dz / v_down)``
    (:func:`mctp.geometry.flight.kinematics.min_link_time`).
    """
    for r in range(r0, r1):
        for e in range(indptr[r], indptr[r + 1]):
            o = indices[e]
            dx = nodes[o, 0] - nodes[r, 0]
            dy = nodes[o, 1] - nodes[r, 1]
            dz = nodes[o, 2] - nodes[r, 2]
            length[e] = np.sqrt(dx * dx + dy * dy + dz * dz)
            vertical = dz / v_up if dz > 0.0 else -dz / v_down
            times[e] = max(np.hypot(dx, dy) / v_horizontal, vertical)


@njit(cache=True, nogil=True)
def query_pairs(xy, rows, query_of, kn_of, targets, dist, hit, sectors):
    """Nearest and sector pairs of rows that share KD-tree queries.

    ``dist, hit`` are ``(u, k)`` query results (nearest first; ``hit == len(targets)``
    where none) over the points ``xy[targets]``; row ``rows[i]`` sits where query
    ``query_of[i]`` was made (the same coordinates, bit for bit), and pairs with:

    - the valid columns among the first ``kn_of[i]`` of its query (the
      ``kn_of[i]`` nearest), unless the columns ``kn_of[i] - 1`` and ``kn_of[i]`` are
      equally far (then which of the tied points a ``kn_of[i]``-query returns is the
      KD-tree's choice: the row is returned in ``tied`` for that query);
    - the first valid column farther than 1e-9 in each angular sector
      (:func:`sector_pairs`, computed once per query).

    Returns ``(a, b, tied)``: the pairs ``a[e] -> b[e]`` (a row's sector pair left out
    when it is among its nearest pairs) and the indices ``i`` of the tied rows.
    """
    u, k = dist.shape
    n_rows = rows.shape[0]
    picks = np.empty((u, max(min(k, sectors), 1)), dtype=np.int64)  # hit indices
    n_picks = np.zeros(u, dtype=np.int64)
    seen = np.zeros(max(sectors, 1), dtype=np.bool_)
    done = np.zeros(u, dtype=np.bool_)
    for i in range(n_rows):
        q = query_of[i]
        if done[q] or sectors == 0:
            continue
        done[q] = True
        n_picks[q] = _sector_picks(xy, rows[i], targets, dist[q], hit[q], sectors, seen,
                                   picks[q])
    cap = 0
    for i in range(n_rows):
        cap += min(kn_of[i], k) + n_picks[query_of[i]]
    out_a = np.empty(cap, dtype=np.int32)
    out_b = np.empty(cap, dtype=np.int32)
    tied = np.empty(n_rows, dtype=np.int64)
    stamp = np.full(targets.shape[0] + 1, -1, dtype=np.int64)  # a row's nearest, by hit
    n, n_tied = 0, 0
    for i in range(n_rows):
        q = query_of[i]
        src = rows[i]
        kn = min(kn_of[i], k)
        if kn < k and dist[q, kn - 1] == dist[q, kn] and np.isfinite(dist[q, kn - 1]):
            tied[n_tied] = i
            n_tied += 1
        else:
            for c in range(kn):
                if np.isfinite(dist[q, c]):
                    stamp[hit[q, c]] = i
                    out_a[n] = src
                    out_b[n] = targets[hit[q, c]]
                    n += 1
        for p in range(n_picks[q]):
            if stamp[picks[q, p]] != i:  # not among the row's nearest already
                out_a[n] = src
                out_b[n] = targets[picks[q, p]]
                n += 1
    return out_a[:n], out_b[:n], tied[:n_tied]
