"""The control network: control points around the buildings and collision-free links.

Control points sit at every building's corners pushed out by the safety margin plus a
small offset (the vertices of the footprint's mitred offset polygon), on altitude layers
from ``min_altitude_m`` up to the roof, plus a roof-clearance point above each corner;
every terminal (station or task) is a node too. Links are straight segments between
nearby points: each control point links to its ``neighbours`` nearest points in a
metric that stretches height by :data:`LAYER_STRETCH` (so neighbours lie on the same or
adjacent layers) and, on its own layer and the one above, to the nearest point in each of
:data:`LINK_SECTORS` angular sectors (long sight lines that the nearest neighbours,
clustered around the point, miss), each terminal to its ``terminal_neighbours`` nearest
points and to
every other terminal within ``radius_m``. A KD-tree and an STRtree give the broad phase,
then an exact segment-versus-prism test with the margin keeps the collision-free links.

Link cost is the minimum flight time under the horizontal, climb and descent speed
limits (:func:`mctp.geometry.flight.kinematics.min_link_time`); links store length and time,
both directions, as CSR arrays.

The build runs on one pool of :func:`build_workers` threads: once the nodes are made, the
compiled kernels load (:func:`warm_kernels`) while the KD-tree queries run (rows at the
same position share a query; :func:`_pipelined`), then the per-query steps
(:mod:`mctp.geometry.network.network_kernels`), the clearance tests
(:meth:`mctp.geometry.prism_clearance.PrismIndex.pairs_clear`) and the link costs in
chunks. The links are those of a plain one-query-per-row numpy build (the tests'
reference, ``tests/geometry/network/network_reference.py``), on any number of threads.

For large cities ``detail_radius_m > 0`` keeps only the nodes of :func:`detail_mask`
(all near the terminals; far from them the roof rings and the points above the
roofscape) and the links between them: the full network's subgraph on those nodes,
built without making the rest.
"""

from __future__ import annotations

import functools
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import shapely
from scipy.spatial import cKDTree

from mctp.domain.types import NetworkSettings
from mctp.errors import InputError
from mctp.geometry.city.buildings import City
from mctp.geometry.flight.kinematics import KinematicLimits
from mctp.geometry.network.network_kernels import (
    csr_link_costs,
    pairs_to_csr,
    query_pairs,
    sector_pairs,
    unique_pairs,
)
from mctp.support.progress import progress_steps

#: Height is stretched by this factor when looking for a point's nearest neighbours.
LAYER_STRETCH = 4.0


@dataclass(frozen=True)
class ControlNetwork:
    """A directed graph of control points; the first ``len(terminal_ids)`` are terminals.

    Parameters
    ----------
    nodes_xyz
        ``(n, 3)`` positions in metres.
    indptr, indices
        CSR structure of the directed links.
    length_m, time_s
        Per link: length and minimum flight time.
    terminal_ids
        Ids of the terminal nodes ``0 .. len(terminal_ids) - 1``.
    margin_m
        Clearance that every link keeps from every building.
    build_s
        Wall time of the build.

    Arrays are kept read-only: a writable one is copied, a read-only one (the builder's
    own, tens of millions of links on a large city) is taken as is.
    """

    nodes_xyz: np.ndarray
    indptr: np.ndarray
    indices: np.ndarray
    length_m: np.ndarray
    time_s: np.ndarray
    terminal_ids: tuple[str, ...]
    margin_m: float
    build_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("nodes_xyz", "indptr", "indices", "length_m", "time_s"):
            arr = getattr(self, name)
            if not isinstance(arr, np.ndarray) or arr.flags.writeable:
                arr = np.array(arr)  # a private copy; a read-only array is taken as is
                arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        object.__setattr__(self, "terminal_ids", tuple(self.terminal_ids))
        if len(self.indptr) != len(self.nodes_xyz) + 1:
            raise InputError("network: indptr must have one entry per node plus one")

    @property
    def n_nodes(self) -> int:
        """Number of nodes."""
        return len(self.nodes_xyz)

    @property
    def n_links(self) -> int:
        """Number of directed links."""
        return len(self.indices)

    @property
    def n_terminals(self) -> int:
        """Number of terminal nodes (they come first)."""
        return len(self.terminal_ids)

    def matrix(self, weight: str = "time_s") -> sp.csr_matrix:
        """The links as a sparse matrix weighted by ``time_s`` or ``length_m``."""
        data = getattr(self, weight)
        return sp.csr_matrix((data, self.indices, self.indptr), shape=(self.n_nodes,) * 2)

    def link_endpoints(self) -> tuple[np.ndarray, np.ndarray]:
        """Source and target node of every directed link."""
        src = np.repeat(np.arange(self.n_nodes), np.diff(self.indptr))
        return src, self.indices

    def to_networkx(self):
        """A ``networkx.DiGraph`` with node ``xyz`` and link ``length_m``/``time_s``."""
        import networkx as nx

        graph = nx.DiGraph()
        for k, xyz in enumerate(self.nodes_xyz):
            attrs = {"xyz": tuple(map(float, xyz))}
            if k < self.n_terminals:
                attrs["terminal"] = self.terminal_ids[k]
            graph.add_node(k, **attrs)
        src, dst = self.link_endpoints()
        graph.add_edges_from(
            (int(a), int(b), {"length_m": float(length), "time_s": float(t)})
            for a, b, length, t in zip(src, dst, self.length_m, self.time_s, strict=True))
        return graph

    def save(self, path: str | Path) -> Path:
        """Write the ``.npz`` cache (``nodes_xyz``, CSR ``indptr``/``indices``, ...)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("wb") as fh:
            np.savez_compressed(
                fh, nodes_xyz=self.nodes_xyz, indptr=self.indptr, indices=self.indices,
                length_m=self.length_m, time_s=self.time_s,
                terminal_ids=np.array(self.terminal_ids, dtype=str),
                margin_m=np.array(self.margin_m), build_s=np.array(self.build_s))
        return path

    @classmethod
    def load(cls, path: str | Path) -> ControlNetwork:
        """Read a network saved by :meth:`save`."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as npz:
                return cls(npz["nodes_xyz"], npz["indptr"], npz["indices"], npz["length_m"],
                           npz["time_s"], tuple(str(t) for t in npz["terminal_ids"]),
                           float(npz["margin_m"]), float(npz["build_s"]))
        except FileNotFoundError:
            raise InputError(f"{path}: no such file") from None
        except (KeyError, ValueError, OSError) as exc:
            raise InputError(f"{path.name}: not a mctp network file ({exc})") from None


def offset_vertices(city: City, offset_m: float, edge_spacing_m: float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The vertices ``(v, 2)`` of every building's footprint, simplified by 0.5 m and
    offset outwards by ``offset_m``, building ``b``'s at ``start[b]:start[b + 1]`` (its
    rings' vertices without each ring's closing repeat, parts of a multipart outline in
    order); ``edge_spacing_m > 0`` adds points along the offset edges at most that far
    apart."""
    polys = shapely.simplify(np.array(city.footprints, dtype=object), 0.5)
    offset = shapely.buffer(polys, offset_m, join_style="mitre", mitre_limit=2.0)
    if edge_spacing_m > 0:
        offset = shapely.segmentize(offset, edge_spacing_m)
    parts, owner = shapely.get_parts(offset, return_index=True)
    xy, ring = shapely.get_coordinates(shapely.get_exterior_ring(parts), return_index=True)
    closing = np.ones(len(ring), dtype=bool)  # each ring's last vertex repeats its first
    closing[:-1] = ring[1:] != ring[:-1]
    count = np.bincount(owner[ring[~closing]], minlength=len(polys))
    return xy[~closing], np.concatenate([[0], np.cumsum(count)])


def layered_points(city: City, margin_m: float, corner_offset_m: float, layer_step_m: float,
                   min_altitude_m: float, edge_spacing_m: float = 0.0
                   ) -> tuple[np.ndarray, np.ndarray]:
    """All control points (n, 3): corners on layers below each roof, and above each roof;
    and each one's ring counted from its building's top (0: the
    roof-clearance ring, 1: the highest layer below it, ...).

    See :func:`layered_corner_points` (which also says which corner each point is over).
    """
    return layered_corner_points(city, margin_m, corner_offset_m, layer_step_m,
                                 min_altitude_m, edge_spacing_m)[:2]


def layered_corner_points(city: City, margin_m: float, corner_offset_m: float,
                          layer_step_m: float, min_altitude_m: float,
                          edge_spacing_m: float = 0.0
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`layered_points` and the corner each point is over (an index into
    :func:`offset_vertices`; points over one corner have the same ``x, y``, bit for bit).

    Building by building, its offset corners on each altitude layer below its roof plus
    the margin, lowest first, then above its roof; the points outside the city's bounds
    or within the margin of a building left out. A corner's clearance is tested once:
    a point at height ``z`` is within the margin of a building exactly when its corner
    is inside that building's inflated footprint and ``z`` is at most the raised roof.
    """
    layers = np.arange(min_altitude_m, city.heights_m.max() + margin_m, layer_step_m)
    corners, start = offset_vertices(city, margin_m + corner_offset_m, edge_spacing_m)
    heights = city.heights_m
    x0, y0, x1, y1 = city.bounds
    inside = ((corners[:, 0] >= x0) & (corners[:, 0] <= x1) & (corners[:, 1] >= y0)
              & (corners[:, 1] <= y1))
    polys, roofs, tree = city.inflated(margin_m)
    pt, bld = tree.query(shapely.points(corners), predicate="intersects")
    ceiling = np.full(len(corners), -np.inf)  # highest raised roof over each corner
    np.maximum.at(ceiling, pt, roofs[bld])
    # building b: its ring of c corners on each of its n levels (layers, then the roof)
    ring = np.diff(start)
    levels = np.searchsorted(layers, heights + margin_m, side="left") + 1
    size = ring * levels
    owner = np.repeat(np.arange(len(heights)), size)
    offset = np.arange(int(size.sum())) - np.repeat(np.cumsum(size) - size, size)
    level = offset // ring[owner]
    corner = start[owner] + offset % ring[owner]
    roof = heights + margin_m + corner_offset_m
    z = roof[owner]
    below = level < levels[owner] - 1
    z[below] = layers[level[below]]
    keep = inside[corner] & (z > ceiling[corner])
    pts = np.column_stack([corners[corner[keep]], z[keep]])
    return pts, (levels[owner] - 1 - level)[keep], corner[keep]


#: Spacing of the exit points around the roof of a building that holds a terminal.
ROOF_EXIT_SPACING_M = 8.0


def rooftop_exit_points(city: City, terminals_xyz: np.ndarray, offset_m: float) -> np.ndarray:
    """Points around the roof edge of every building with a terminal on top (a station).

    A drone leaving a rooftop station crosses the roof's edge somewhere; with the corners
    alone it detours, so the roof's offset outline gets points every
    :data:`ROOF_EXIT_SPACING_M`, at the terminal's height.
    """
    polys, roofs, tree = city.inflated(0.0)
    term, bld = tree.query(shapely.points(terminals_xyz[:, :2]), predicate="intersects")
    above = terminals_xyz[term, 2] > roofs[bld]
    term, bld = term[above], bld[above]
    outlines = shapely.segmentize(
        shapely.buffer(polys[bld], offset_m, join_style="mitre", mitre_limit=2.0),
        ROOF_EXIT_SPACING_M)
    xy, ring = shapely.get_coordinates(shapely.get_exterior_ring(outlines), return_index=True)
    closing = np.ones(len(ring), dtype=bool)  # each ring's last vertex repeats its first
    closing[:-1] = ring[1:] != ring[:-1]
    pts = np.column_stack([xy[~closing], terminals_xyz[term[ring[~closing]], 2]])
    return pts[city.points_clear_nearby(pts, offset_m / 2)]


def layer_index(z: np.ndarray, min_altitude_m: float, layer_step_m: float) -> np.ndarray:
    """The altitude layer nearest to each height ``z``."""
    return np.maximum(0, np.rint((np.asarray(z) - min_altitude_m) / layer_step_m)).astype(int)


#: ``detail_radius_m`` that ``benchmarks/big_city.py`` measures by default (see docs/geometry.md).
LARGE_CITY_DETAIL_RADIUS_M = 300.0

#: Angular sectors of the direction links (see :func:`_candidate_links`).
LINK_SECTORS = 16

#: Query rows per KD-tree call (bounds the memory of a query on a large city).
QUERY_CHUNK = 16_384

#: Candidate links per clearance call (one call per thread at a time).
CLEAR_CHUNK = 100_000


def build_workers() -> int:
    """Threads of the KD-tree queries and clearance tests (at most 2; same links)."""
    return max(1, min(os.cpu_count() or 1, 2))


def _query(tree: cKDTree, points: np.ndarray, k: int, radius_m: float, workers: int = 0
           ) -> tuple[np.ndarray, np.ndarray]:
    """``tree.query`` shaped ``(len(points), k)``; ``workers`` threads (0: the build's)."""
    dist, hit = tree.query(points, k=k, distance_upper_bound=radius_m,
                           workers=workers or build_workers())
    return dist.reshape(len(points), k), hit.reshape(len(points), k)


def _sector_links(nodes: np.ndarray, rows: np.ndarray, tree: cKDTree, targets: np.ndarray,
                  k: int, sectors: int, radius_m: float) -> np.ndarray:
    """Pairs from each node of ``rows`` to its horizontally nearest ``targets`` node in
    each of ``sectors`` equal angular sectors, among its ``k`` nearest within ``radius_m``.
    """
    a, b = _sector_pairs(nodes, rows, tree, targets, k, sectors, radius_m)
    return np.column_stack([a, b]).astype(np.int64)


def _sector_pairs(nodes, rows, tree, targets, k, sectors, radius_m):
    """:func:`_sector_links` as two int32 arrays."""
    k = min(k, len(targets))
    xy = np.ascontiguousarray(nodes[:, :2])
    firsts, seconds = [np.empty(0, np.int32)], [np.empty(0, np.int32)]
    for lo in range(0, len(rows), QUERY_CHUNK):
        part = rows[lo:lo + QUERY_CHUNK]
        dist, hit = _query(tree, xy[part], k, radius_m)
        a, b = sector_pairs(xy, part, targets, dist, hit, sectors)
        firsts.append(a)
        seconds.append(b)
    return np.concatenate(firsts), np.concatenate(seconds)


def _nearest_pairs(nodes, rows, tree, targets, k, radius_m, workers=0):
    """Pairs from each node of ``rows`` to its ``k`` horizontally nearest ``targets``."""
    firsts, seconds = [np.empty(0, np.int32)], [np.empty(0, np.int32)]
    for lo in range(0, len(rows), QUERY_CHUNK):
        part = rows[lo:lo + QUERY_CHUNK]
        dist, hit = _query(tree, nodes[part, :2], k, radius_m, workers)
        ok = np.isfinite(dist)
        firsts.append(np.broadcast_to(part[:, None], ok.shape)[ok].astype(np.int32))
        seconds.append(targets[hit[ok]].astype(np.int32))
    return np.concatenate(firsts), np.concatenate(seconds)


#: Queries per task of the candidate search (tasks share the build's threads).
TASK_QUERIES = 4096


def _layer_tasks(nodes: np.ndarray, by_layer: dict, other: int, keep: np.ndarray | None,
                 neighbours: int, sectors: int, radius_m: float,
                 sites: np.ndarray | None = None, xy: np.ndarray | None = None) -> list:
    """Tasks giving the pairs into layer ``other`` from its own nodes and from those one
    layer below: ``(query, pairs)`` each, ``pairs(*query())`` the ``(a, b)`` int32 arrays
    (``query`` the KD-tree part, ``pairs`` the compiled one).

    Each of those rows pairs with its ``neighbours`` nearest nodes of ``other`` (plus
    one on its own layer: itself) and with the nearest in each of ``sectors`` angular
    sectors among its ``4 x neighbours`` nearest, within ``radius_m``
    (:func:`mctp.geometry.network.network_kernels.query_pairs`). A KD-tree query depends only on the
    point queried, so rows at the same position (a corner on both layers, or on one
    layer twice) share one query; a task makes up to :data:`TASK_QUERIES` of them.
    Rows share a query when their ``sites`` (integer labels, equal only for equal
    ``x, y``) are equal, or by default when their ``x, y`` are equal bit for bit.
    ``xy`` is ``nodes[:, :2]`` as a contiguous array (made when not given).
    """
    targets = by_layer[other]
    parts, kns = [], []
    for lv, extra in ((other, 1), (other - 1, 0)):
        if lv in by_layer:
            rows = by_layer[lv] if keep is None else by_layer[lv][keep[by_layer[lv]]]
            parts.append(rows)
            kns.append(np.full(len(rows), min(neighbours + extra, len(targets))))
    rows = np.concatenate(parts)
    if not len(rows):
        return []
    kn_of = np.concatenate(kns)
    xy = np.ascontiguousarray(nodes[:, :2]) if xy is None else xy
    if sites is None:
        label = np.ascontiguousarray(xy[rows]).view(np.dtype((np.void, 16))).ravel()
    else:
        label = sites[rows]
    _, first, query_of = np.unique(label, return_index=True, return_inverse=True)
    tree = cKDTree(xy[targets])
    k = min(4 * neighbours, len(targets))
    order = np.argsort(query_of, kind="stable")  # rows grouped by query
    bounds = np.searchsorted(query_of[order], np.arange(0, len(first) + TASK_QUERIES,
                                                         TASK_QUERIES))

    def query(lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        q0, q1 = query_of[order[lo]], query_of[order[hi - 1]] + 1
        return _query(tree, xy[rows[first[q0:q1]]], k, radius_m, workers=1)

    def pairs(lo: int, hi: int, dist: np.ndarray, hit: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray]:
        sel = order[lo:hi]
        q0 = query_of[sel[0]]
        a, b, tied = query_pairs(xy, rows[sel], (query_of[sel] - q0).astype(np.int64),
                                 kn_of[sel], targets, dist, hit, sectors)
        firsts, seconds = [a], [b]
        for kn in np.unique(kn_of[sel][tied]):
            again = rows[sel][tied][kn_of[sel][tied] == kn]
            a, b = _nearest_pairs(nodes, again, tree, targets, int(kn), radius_m, workers=1)
            firsts.append(a)
            seconds.append(b)
        return np.concatenate(firsts), np.concatenate(seconds)

    return [(functools.partial(query, lo, hi), functools.partial(pairs, lo, hi))
            for lo, hi in zip(bounds[:-1], bounds[1:], strict=False) if hi > lo]


def _terminal_tasks(nodes: np.ndarray, n_terminals: int, terminal_neighbours: int,
                    radius_m: float, free_slope: float) -> list:
    """Tasks giving the terminals' pairs (see :func:`_candidate_links`)."""
    terminals = np.arange(n_terminals)

    def nearest() -> tuple[np.ndarray, np.ndarray]:
        stretched = nodes * np.array([1.0, 1.0, LAYER_STRETCH])
        kt = min(terminal_neighbours + 1, len(nodes))
        dist, hit = _query(cKDTree(stretched), stretched[:n_terminals], kt, radius_m,
                           workers=1)
        ok = np.isfinite(dist)
        return np.broadcast_to(terminals[:, None], ok.shape)[ok], hit[ok]

    def level() -> tuple[np.ndarray, np.ndarray]:
        # links along which a climb or descent costs no time: |dz| within the free slope
        kc = min(4 * terminal_neighbours, len(nodes))
        dist, hit = _query(cKDTree(nodes[:, :2]), nodes[:n_terminals, :2], kc, radius_m,
                           workers=1)
        ok = np.isfinite(dist)
        dz = np.abs(nodes[np.where(ok, hit, 0), 2] - nodes[:n_terminals, None, 2])
        ok &= dz <= free_slope * dist
        return np.broadcast_to(terminals[:, None], ok.shape)[ok], hit[ok]

    def each_other() -> tuple[np.ndarray, np.ndarray]:
        tt = cKDTree(nodes[:n_terminals]).query_pairs(radius_m, output_type="ndarray")
        return tt[:, 0], tt[:, 1]

    return [level, nearest, each_other]


def _plain_layer_pairs(nodes, by_layer, keep, neighbours, sectors, radius_m):
    """The layer pairs of :func:`_candidate_links` one query at a time (no sector links,
    or no neighbours): each node's nearest on its own layer and on the layer above."""
    trees = {lv: cKDTree(nodes[idx, :2]) for lv, idx in by_layer.items()}
    firsts, seconds = [np.empty(0, np.int32)], [np.empty(0, np.int32)]
    for lv, idx in by_layer.items():
        rows = idx if keep is None else idx[keep[idx]]
        if not len(rows):
            continue
        for other in (lv, lv + 1):
            if other not in trees:
                continue
            k = min(neighbours + (other == lv), len(by_layer[other]))
            pairs = [_nearest_pairs(nodes, rows, trees[other], by_layer[other], k, radius_m)]
            if sectors > 0:
                pairs.append(_sector_pairs(nodes, rows, trees[other], by_layer[other],
                                           4 * neighbours, sectors, radius_m))
            for a, b in pairs:
                firsts.append(a)
                seconds.append(b)
    return np.concatenate(firsts), np.concatenate(seconds)


#: Bytes of KD-tree query results made ahead of the compiled step (see :func:`_pipelined`).
LOOKAHEAD_BYTES = 256 * 2**20


def _pipelined(pool: ThreadPoolExecutor, stages, ready=None, lookahead: int = 8,
               meanwhile=None) -> list:
    """``pairs(*query())`` of every ``(query, pairs)`` stage, on ``pool``'s threads.

    A pool thread makes the query (up to ``lookahead`` stages ahead), then its compiled
    step too when ``ready`` (a :class:`threading.Event`: the step's kernel is loaded,
    :func:`warm_kernels`) is set; else the step goes back on the pool, behind the queries
    already submitted (so a thread waits for the kernel only when it has no query left to
    make): the queries hold no GIL and go on while the kernels load. ``stages`` may be an
    iterator (each stage is submitted as soon as it is made); ``meanwhile`` (a callable)
    runs on this thread once the first stages are submitted.
    """
    from collections import deque

    def stage(query, pairs):
        dist, hit = query()
        if ready is None or ready.is_set():
            return pairs(dist, hit), None
        return None, (pairs, dist, hit)

    def step(pairs, dist, hit):
        return pairs(dist, hit), None

    ahead: deque = deque()  # stages and deferred steps, in submission order
    waiting = iter(stages)
    out = []

    def refill() -> None:
        while len(ahead) < lookahead:
            nxt = next(waiting, None)
            if nxt is None:
                return
            ahead.append(pool.submit(stage, *nxt))

    refill()
    if meanwhile is not None:
        meanwhile()
    while ahead:
        done, rest = ahead.popleft().result()
        if rest is None:
            out.append(done)
        else:
            ahead.append(pool.submit(step, *rest))
        refill()
    return out


@dataclass(frozen=True)
class LinkRule:
    """Which candidate pairs the broad phase makes (see :func:`_candidate_pairs`).

    Parameters
    ----------
    neighbours
        Nearest nodes each node pairs with, on its own layer and on the layer above.
    terminal_neighbours
        Nearest nodes each terminal pairs with.
    radius_m
        Farthest a pair reaches (horizontally; terminals: in the stretched metric).
    free_slope
        The slower vertical speed over the horizontal one: a terminal also pairs with the
        nodes it can climb or descend to at no cost in time.
    sectors
        Angular sectors of the direction links (0: none).
    """

    neighbours: int
    terminal_neighbours: int
    radius_m: float
    free_slope: float = 0.0
    sectors: int = LINK_SECTORS


def _candidate_links(nodes: np.ndarray, layers: np.ndarray, n_terminals: int, rule: LinkRule,
                     keep: np.ndarray | None = None,
                     pool: ThreadPoolExecutor | None = None) -> np.ndarray:
    """Undirected candidate pairs (m, 2) with ``i < j``, before the collision test.

    :func:`_candidate_pairs` as one array.
    """
    return np.column_stack(_candidate_pairs(nodes, layers, n_terminals, rule, keep, pool))


def _candidate_pairs(nodes: np.ndarray, layers: np.ndarray, n_terminals: int, rule: LinkRule,
                     keep: np.ndarray | None = None,
                     pool: ThreadPoolExecutor | None = None,
                     sites: np.ndarray | None = None, ready=None, meanwhile=None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Undirected candidate pairs ``(i, j)``, ``i < j``, lexicographically sorted, before
    the collision test.

    With the settings of ``rule``: every node pairs with its ``neighbours`` nearest nodes
    (horizontal distance, within ``radius_m``) on its own layer and on the layer above;
    every terminal also pairs with its ``terminal_neighbours`` nearest nodes, with the
    nodes among its ``4 x terminal_neighbours`` horizontally nearest that it can climb or
    descend to at no cost in time (``|dz| <= free_slope * dxy``, the free slope being the
    slower vertical speed over the horizontal one), and with all terminals within
    ``radius_m``. Nearest neighbours cluster around a point, so every node also pairs, on
    its own layer and on the layer above, with the nearest node in each of ``sectors``
    angular sectors among its ``4 x neighbours`` nearest (direction links: long sight
    lines along streets, which the nearest neighbours alone miss).

    ``keep`` (a mask over the nodes; terminals must be kept) gives the pairs of the
    kept nodes among those of all nodes: the same queries over all nodes, made only from
    kept nodes, and the pairs with a dropped end left out. The queries run as tasks on
    ``pool`` (default: a pool of :func:`build_workers` threads); ``sites`` see
    :func:`_layer_tasks`, ``ready`` and ``meanwhile`` :func:`_pipelined`.
    """
    def kept(pair: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        a, b = pair
        if keep is not None:
            both = keep[a] & keep[b]
            a, b = a[both], b[both]
        return np.asarray(a, dtype=np.int32), np.asarray(b, dtype=np.int32)

    neighbours, sectors, radius_m = rule.neighbours, rule.sectors, rule.radius_m
    by_layer = {int(lv): np.flatnonzero(layers == lv) for lv in np.unique(layers)}
    own_pool = pool is None
    pool = ThreadPoolExecutor(build_workers()) if own_pool else pool
    try:
        done = [pool.submit(lambda task=task: kept(task()))
                for task in _terminal_tasks(nodes, n_terminals, rule.terminal_neighbours,
                                            radius_m, rule.free_slope)]
        if sectors > 0 and neighbours > 0:
            xy = np.ascontiguousarray(nodes[:, :2])
            stages = (stage for other in by_layer for stage in _layer_tasks(
                nodes, by_layer, other, keep, neighbours, sectors, radius_m, sites, xy))
            ahead = LOOKAHEAD_BYTES // (16 * TASK_QUERIES * 4 * neighbours)  # dist + hit
            pairs = _pipelined(pool, stages, ready, max(2, ahead), meanwhile)
        else:
            if meanwhile is not None:
                meanwhile()
            pairs = [_plain_layer_pairs(nodes, by_layer, keep, neighbours, sectors, radius_m)]
        pairs = [kept(p) for p in pairs] + [d.result() for d in done]
    finally:
        if own_pool:
            pool.shutdown()
    firsts = [p[0] for p in pairs]
    seconds = [p[1] for p in pairs]
    del pairs
    a, b = np.concatenate(firsts), np.concatenate(seconds)
    firsts.clear()
    seconds.clear()
    return unique_pairs(a, b, len(nodes))


#: Far from the terminals a reduced network keeps the nodes above this quantile of the
#: roof heights plus the margin (see :func:`detail_mask`).
FAR_ROOF_QUANTILE = 0.9


def detail_mask(nodes: np.ndarray, is_roof: np.ndarray, n_terminals: int,
                detail_radius_m: float, floor_z: float = np.inf) -> np.ndarray | None:
    """Which nodes a network with ``detail_radius_m`` keeps (``None``: all, when 0).

    The terminals and every node within ``detail_radius_m`` (horizontally) of a terminal;
    farther away, each building's roof-clearance ring (``is_roof``) and the nodes at or
    above ``floor_z``. Far from the terminals routes fly over the roofs and around the
    tall buildings (in the full network nearly all the nodes that routes between
    terminals use far from every terminal are roof-clearance points), so the corners on
    the layers below the roofscape are left out.
    """
    if detail_radius_m <= 0 or n_terminals == 0:
        return None
    dist, _ = cKDTree(nodes[:n_terminals, :2]).query(
        nodes[:, :2], k=1, distance_upper_bound=detail_radius_m, workers=build_workers())
    keep = np.isfinite(dist) | is_roof | (nodes[:, 2] >= floor_z)
    keep[:n_terminals] = True
    return keep


def _clear_pairs(city: City, nodes: np.ndarray, first: np.ndarray, second: np.ndarray,
                 margin_m: float, progress: bool, pool: ThreadPoolExecutor | None = None
                 ) -> np.ndarray:
    """Whether each candidate pair's segment ``first[e] -> second[e]`` keeps the margin
    (chunks on ``pool``'s threads; default: a pool of :func:`build_workers`)."""
    index = city.prism_index(margin_m)
    xyz = np.ascontiguousarray(nodes, dtype=np.float64)
    first = np.ascontiguousarray(first, dtype=np.int64)
    second = np.ascontiguousarray(second, dtype=np.int64)
    clear = np.empty(len(first), dtype=bool)

    def test(lo: int) -> None:
        index.pairs_clear(xyz, first, second, clear, lo, min(lo + CLEAR_CHUNK, len(first)))

    starts = range(0, len(first), CLEAR_CHUNK)
    own_pool = pool is None
    pool = ThreadPoolExecutor(build_workers()) if own_pool else pool
    try:
        for _ in progress_steps(pool.map(test, starts), "collision-testing links",
                                enabled=progress, total=len(starts)):
            pass
    finally:
        if own_pool:
            pool.shutdown()
    return clear


def warm_kernels(first: threading.Event | None = None) -> None:
    """Load the build's compiled kernels: each called once on tiny input of the types the
    build passes, so the cached machine code is what loads (no city is touched).

    numba's first call in a process also sets up its compiler (Python work that holds
    the GIL); the build runs this on a pool thread once the nodes are made, so
    that it overlaps the KD-tree queries (which release the GIL). Run alongside the node
    making it would share the GIL with it, each waiting on the other's switch interval at
    every numpy and shapely call, and the queries would start later. ``first`` is set
    once the first kernel the build calls (the per-query step,
    :func:`~mctp.geometry.network.network_kernels.query_pairs`) is loaded.
    """
    from shapely.geometry import box

    from mctp.geometry.prism_clearance import PrismIndex

    xy, one, empty = np.zeros((1, 2)), np.zeros(1, dtype=np.int64), np.zeros(0, np.int64)
    try:
        query_pairs(xy, one, one, one + 1, one, np.zeros((1, 1)), np.zeros((1, 1), np.int64),
                    1)
    finally:
        if first is not None:
            first.set()
    unique_pairs(np.zeros(1, np.int32), np.zeros(1, np.int32), 1)
    indptr, indices = pairs_to_csr(empty, empty, 1)
    csr_link_costs(np.zeros((1, 3)), indptr, indices, 1.0, 1.0, 1.0, 0, 0, np.empty(0),
                   np.empty(0))
    heights = np.ones(1)
    heights.setflags(write=False)  # as a City's
    PrismIndex([box(0.0, 0.0, 1.0, 1.0)], heights, 1.0).pairs_clear(np.zeros((1, 3)), empty,
                                                                    empty)


def build_network(city: City, terminals_xyz: np.ndarray, terminal_ids, limits: KinematicLimits,
                  settings: NetworkSettings, progress: bool = False) -> ControlNetwork:
    """Build the control network of ``city`` with the given terminals.

    Parameters
    ----------
    city
        The buildings.
    terminals_xyz, terminal_ids
        Stations and tasks, ``(t, 3)`` and their ids; they become nodes ``0 .. t-1``.
    limits
        Speed limits for the link times.
    settings
        How the network is laid (:class:`mctp.domain.types.NetworkSettings`). With
        ``detail_radius_m > 0`` the network is the full network's subgraph on the nodes
        of :func:`detail_mask` (every link between two kept nodes, and no other).
    progress
        Show a progress bar on the collision tests.

    Raises
    ------
    InputError
        When a terminal is inside a building's margin.
    """
    start = time.perf_counter()
    with ThreadPoolExecutor(build_workers()) as pool:
        return _build_on_pool(pool, start, city, terminals_xyz, terminal_ids, limits, settings,
                              progress)


def _network_nodes(city: City, terminals_xyz: np.ndarray, settings: NetworkSettings
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The nodes of the network (terminals first, then the layered corner points, then
    the rooftop exits), each one's site (rows at one site share their KD-tree query,
    :func:`_layer_tasks`) and the mask of the nodes kept (:func:`detail_mask`)."""
    s = settings
    points, rank, corner = layered_corner_points(
        city, s.margin_m, s.corner_offset_m, s.layer_step_m, s.min_altitude_m,
        s.edge_spacing_m)
    exits = rooftop_exit_points(city, terminals_xyz, s.margin_m + s.corner_offset_m)
    nodes = np.concatenate([terminals_xyz, points, exits])
    n_t, n_c = len(terminals_xyz), int(corner.max(initial=-1)) + 1
    sites = np.concatenate([n_c + np.arange(n_t), corner,
                            n_c + n_t + np.arange(len(exits))])
    keep = detail_mask(nodes, np.concatenate([np.zeros(n_t, dtype=bool), rank == 0,
                                              np.ones(len(exits), dtype=bool)]),
                       n_t, s.detail_radius_m,
                       float(np.quantile(city.heights_m, FAR_ROOF_QUANTILE)) + s.margin_m)
    return nodes, sites, keep


def _link_costs(pool: ThreadPoolExecutor, nodes: np.ndarray, indptr: np.ndarray,
                indices: np.ndarray, limits: KinematicLimits) -> tuple[np.ndarray, np.ndarray]:
    """The length and the time of every link of the CSR ``indptr, indices`` (the rows
    halved by links between two of ``pool``'s threads)."""
    length, times = np.empty(len(indices)), np.empty(len(indices))
    cut = int(np.searchsorted(indptr, indptr[-1] // 2))  # rows halved by links
    list(pool.map(lambda rows: csr_link_costs(
        nodes, indptr, indices, limits.v_horizontal, limits.v_up, limits.v_down,
        rows[0], rows[1], length, times), [(0, cut), (cut, len(nodes))]))
    return length, times


def _build_on_pool(pool: ThreadPoolExecutor, start: float, city: City,
                   terminals_xyz: np.ndarray, terminal_ids, limits: KinematicLimits,
                   settings: NetworkSettings, progress: bool) -> ControlNetwork:
    """:func:`build_network` on ``pool``, ``start`` the build's start time; the kernels
    load on ``pool`` (:func:`warm_kernels`) from when the nodes are made."""
    terminals_xyz = np.asarray(terminals_xyz, dtype=float).reshape(-1, 3)
    terminal_ids = tuple(terminal_ids)
    margin_m = settings.margin_m
    blocked = ~city.points_clear(terminals_xyz, margin_m)
    if blocked.any():
        k = int(np.flatnonzero(blocked)[0])
        bld = city.building_at(terminals_xyz[k], margin_m)
        raise InputError(f"terminal '{terminal_ids[k]}' at {terminals_xyz[k].round(2).tolist()} "
                         f"is within the {margin_m:g} m safety margin of building '{bld}'")
    nodes, sites, keep = _network_nodes(city, terminals_xyz, settings)
    layers = layer_index(nodes[:, 2], settings.min_altitude_m, settings.layer_step_m)
    stepping = threading.Event()  # set when the per-query step's kernel is loaded
    warm = pool.submit(warm_kernels, stepping)
    rule = LinkRule(settings.neighbours, settings.terminal_neighbours, settings.radius_m,
                    min(limits.v_down, limits.v_up) / limits.v_horizontal)
    first, second = _candidate_pairs(nodes, layers, len(terminals_xyz), rule, keep=keep,
                                     pool=pool, sites=sites, ready=stepping,
                                     meanwhile=functools.partial(city.prism_index, margin_m))
    warm.result()
    clear = _clear_pairs(city, nodes, first, second, margin_m, progress, pool)
    first, second = first[clear], second[clear]
    del clear
    if keep is not None:  # number the kept nodes in order (terminals stay first)
        new_index = np.cumsum(keep) - 1
        nodes, first, second = nodes[keep], new_index[first], new_index[second]
    nodes = np.ascontiguousarray(nodes)
    indptr, indices = pairs_to_csr(first, second, len(nodes))
    del first, second
    length, times = _link_costs(pool, nodes, indptr, indices, limits)
    for arr in (nodes, indptr, indices, length, times):  # handed over, not copied
        arr.setflags(write=False)
    return ControlNetwork(nodes, indptr, indices, length, times, terminal_ids, margin_m,
                          time.perf_counter() - start)


def network_for(site, progress: bool = False) -> ControlNetwork:
    """The control network of a :class:`mctp.geometry.legs.site.Site` (its terminals
    are taken as clear of the city: :meth:`mctp.scenario.definition.Scenario.check_against_city`
    checks a scenario's first)."""
    from mctp.geometry.legs.kernels import KERNEL_MODULES
    from mctp.support.compile_notice import announce_compilation

    announce_compilation(KERNEL_MODULES, progress)
    return build_network(site.city, site.terminal_xyz, site.terminal_ids, site.limits,
                         site.network, progress)


def denser_settings(settings):
    """Settings for a reference network about 4x denser than ``settings``.

    Half the layer step (2x the layers), points along every offset edge at most 12 m
    apart (or half the given spacing; about 2x the points per layer) and twice the
    neighbours, so that links reach as far as before.
    """
    import dataclasses

    spacing = settings.edge_spacing_m / 2 if settings.edge_spacing_m > 0 else 12.0
    return dataclasses.replace(settings, layer_step_m=settings.layer_step_m / 2,
                               edge_spacing_m=spacing, neighbours=2 * settings.neighbours,
                               terminal_neighbours=4 * settings.terminal_neighbours)


def merge_networks(a: ControlNetwork, b: ControlNetwork) -> ControlNetwork:
    """The union of two networks on the same terminals: nodes matched by position.

    Used to make a reference network that contains every route of ``a``: routes on the
    union are never slower than on either.
    """
    if a.terminal_ids != b.terminal_ids:
        raise ValueError("networks have different terminals")
    nodes = np.concatenate([a.nodes_xyz, b.nodes_xyz])
    _, first, inverse = np.unique(np.round(nodes, 3), axis=0, return_index=True,
                                  return_inverse=True)
    # keep terminals first: order unique nodes by first occurrence
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    new_index = rank[inverse.ravel()]
    merged_xyz = nodes[first[order]]
    src_a, dst_a = a.link_endpoints()
    src_b, dst_b = b.link_endpoints()
    offset = a.n_nodes
    src = np.concatenate([new_index[src_a], new_index[src_b + offset]])
    dst = np.concatenate([new_index[dst_a], new_index[dst_b + offset]])
    matrix = sp.coo_matrix((np.concatenate([a.time_s, b.time_s]), (src, dst)),
                           shape=(len(merged_xyz),) * 2).tocsr()
    matrix.sum_duplicates()  # same link twice has the same time; halve below
    counts = sp.coo_matrix((np.ones(len(src)), (src, dst)), shape=matrix.shape).tocsr()
    matrix.data /= counts.data
    matrix.sort_indices()
    s, d = np.repeat(np.arange(matrix.shape[0]), np.diff(matrix.indptr)), matrix.indices
    length = np.linalg.norm(merged_xyz[d] - merged_xyz[s], axis=1)
    return ControlNetwork(merged_xyz, matrix.indptr.astype(np.int64), d.astype(np.int32),
                          length, matrix.data, a.terminal_ids, min(a.margin_m, b.margin_m),
                          a.build_s + b.build_s)
