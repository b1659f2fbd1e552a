"""The control network's link generation in plain numpy, one KD-tree query per row.

The oracle of ``tests/geometry/network/test_network_build.py``: the compiled candidate
generation and CSR assembly of :mod:`mctp.geometry.network.control_network` must give
exactly these links, in this order, with these lengths and times.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from mctp.geometry.flight.kinematics import min_link_time
from mctp.geometry.network.control_network import LAYER_STRETCH, LINK_SECTORS


def sector_links(nodes, rows, tree, targets, k, sectors, radius_m):
    k = min(k, len(targets))
    dist, hit = tree.query(nodes[rows, :2], k=k, distance_upper_bound=radius_m)
    dist, hit = dist.reshape(len(rows), k), hit.reshape(len(rows), k)
    ok = np.isfinite(dist) & (dist > 1e-9)
    r, c = np.nonzero(ok)
    other = targets[hit[r, c]]
    delta = nodes[other, :2] - nodes[rows[r], :2]
    sector = ((np.arctan2(delta[:, 1], delta[:, 0]) + np.pi) / (2 * np.pi) * sectors)
    key = r.astype(np.int64) * sectors + np.minimum(sector.astype(np.int64), sectors - 1)
    _, first = np.unique(key, return_index=True)
    return np.column_stack([rows[r[first]], other[first]])


def candidate_links(nodes, layers, n_terminals, neighbours, terminal_neighbours, radius_m,
                    free_slope=0.0, sectors=LINK_SECTORS):
    pairs = []
    by_layer = {int(lv): np.flatnonzero(layers == lv) for lv in np.unique(layers)}
    trees = {lv: cKDTree(nodes[idx, :2]) for lv, idx in by_layer.items()}
    for lv, idx in by_layer.items():
        for other in (lv, lv + 1):
            if other not in trees:
                continue
            k = min(neighbours + (other == lv), len(by_layer[other]))
            dist, hit = trees[other].query(nodes[idx, :2], k=k, distance_upper_bound=radius_m)
            dist, hit = dist.reshape(len(idx), k), hit.reshape(len(idx), k)
            ok = np.isfinite(dist)
            rows = np.broadcast_to(idx[:, None], ok.shape)[ok]
            pairs.append(np.column_stack([rows, by_layer[other][hit[ok]]]))
            if sectors > 0:
                pairs.append(sector_links(nodes, idx, trees[other], by_layer[other],
                                          4 * neighbours, sectors, radius_m))
    stretched = nodes * np.array([1.0, 1.0, LAYER_STRETCH])
    kt = min(terminal_neighbours + 1, len(nodes))
    dist, hit = cKDTree(stretched).query(stretched[:n_terminals], k=kt,
                                         distance_upper_bound=radius_m)
    dist, hit = dist.reshape(n_terminals, kt), hit.reshape(n_terminals, kt)
    ok = np.isfinite(dist)
    rows = np.broadcast_to(np.arange(n_terminals)[:, None], ok.shape)[ok]
    pairs.append(np.column_stack([rows, hit[ok]]))
    kc = min(4 * terminal_neighbours, len(nodes))
    dist, hit = cKDTree(nodes[:, :2]).query(nodes[:n_terminals, :2], k=kc,
                                            distance_upper_bound=radius_m)
    dist, hit = dist.reshape(n_terminals, kc), hit.reshape(n_terminals, kc)
    ok = np.isfinite(dist)
    dz = np.abs(nodes[np.where(ok, hit, 0), 2] - nodes[:n_terminals, None, 2])
    ok &= dz <= free_slope * dist
    rows = np.broadcast_to(np.arange(n_terminals)[:, None], ok.shape)[ok]
    pairs.append(np.column_stack([rows, hit[ok]]))
    tt = cKDTree(nodes[:n_terminals]).query_pairs(radius_m, output_type="ndarray")
    if len(tt):
        pairs.append(tt)
    pairs = np.sort(np.concatenate(pairs), axis=1).astype(np.int64)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    key = np.unique(pairs[:, 0] * len(nodes) + pairs[:, 1])
    return np.column_stack([key // len(nodes), key % len(nodes)])


def reference_links(city, nodes, pairs, margin_m, limits):
    """CSR ``indptr, indices, length_m, time_s`` of the clear ``pairs``, as before."""
    keep = city.segments_clear(nodes[pairs[:, 0]], nodes[pairs[:, 1]], margin_m)
    pairs = pairs[keep]
    src = np.concatenate([pairs[:, 0], pairs[:, 1]])
    dst = np.concatenate([pairs[:, 1], pairs[:, 0]])
    delta = nodes[dst] - nodes[src]
    length = np.linalg.norm(delta, axis=1)
    times = min_link_time(np.hypot(delta[:, 0], delta[:, 1]), delta[:, 2], limits)
    order = np.lexsort((dst, src))
    src, dst, length, times = src[order], dst[order], length[order], times[order]
    indptr = np.zeros(len(nodes) + 1, dtype=np.int64)
    np.add.at(indptr, src + 1, 1)
    indptr = np.cumsum(indptr)
    return indptr, dst.astype(np.int32), length, times
