"""Shortest-time routes on the control network (one Dijkstra per source, scipy).

Two tables hold them: a :class:`RouteTable` searches every terminal up front (dense
flight data), an :class:`OnDemandRoutes` searches each source when a route from it is
first asked for, cut at a time limit (sparse flight data).

A network route visits control points on discrete altitude layers and at discrete points
along the buildings' offset outlines. :func:`best_route` turns it into the polyline a
drone flies: it also considers the route that a Dijkstra with discounted vertical costs
finds (its climbs and descents are then spread along the ground track, see
:func:`relevelled`), and refines the faster one with a :class:`RouteRefiner`, which drops
vertices that a straight collision-free segment can skip, slides the others along the
offset outline they lie on and moves them to their best clear heights.
"""

from __future__ import annotations

import math
import multiprocessing as mp
import os
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from mctp.geometry.network.control_network import ControlNetwork
from mctp.geometry.routes.route_refine import (
    Speeds,
    edges_meeting,
    polyline_time,
    refine,
    relevel,
    walk_back,
    walk_forward,
)
from mctp.support.kernel_loading import while_workers_run
from mctp.support.process_pool import fork_pool_allowed

#: Vertical costs are multiplied by this in the alternative Dijkstra of :class:`RouteTable`.
ALTERNATIVE_VERTICAL_WEIGHT = 0.6

#: :func:`best_route` leaves a network route alone when its time is within this factor
#: of the straight-line bound (no route can then be faster by more than the factor).
REFINE_ABOVE_BOUND = 1.01


class _LinkMatrices:
    """The link matrices that route searches run on, each made when first asked for.

    ``time_s``: the links weighted by their times; ``alternative``: by the alternative
    weights (:func:`_alternative_matrix`); ``to`` and ``alternative_to``: the same on the
    reversed links, for backwards searches. A cache: it fills as searches ask.
    """

    def __init__(self, network: ControlNetwork) -> None:
        self.network = network
        self._made: dict = {}

    def __call__(self, name: str):
        """The link matrix ``name``, made once."""
        cache = self._made
        if name not in cache:
            if name in ("to", "alternative_to"):  # the reversed links
                # one transpose of the links' positions serves both weights: the two
                # matrices share their index arrays (as the forward ones do)
                if "reversed_order" not in cache:
                    links = self("time_s")
                    order = sp.csr_matrix((np.arange(links.nnz, dtype=np.float64),
                                           links.indices, links.indptr),
                                          shape=links.shape).T.tocsr()
                    cache["reversed_order"] = order
                order = cache["reversed_order"]
                forward = self("time_s" if name == "to" else "alternative")
                cache[name] = sp.csr_matrix((forward.data[order.data.astype(np.int64)],
                                             order.indices, order.indptr),
                                            shape=forward.shape)
            else:
                cache[name] = (_alternative_matrix(self.network) if name == "alternative"
                               else self.network.matrix(name))
        return cache[name]


class _GrowingAlternatives:
    """Each source's search of the alternative routes, cut just beyond the slowest route
    asked for from it so far and run again (at least twice as far) for a slower one.

    The alternative routes of a table that stores none and cuts no search at a source's
    limit. A cache: it fills as routes are asked for.
    """

    def __init__(self, matrices: _LinkMatrices) -> None:
        self.matrices = matrices
        self._rows: dict = {}  # source: (limit, predecessors)

    def predecessors(self, source: int, time_s: float) -> np.ndarray:
        """Predecessors of the alternative routes from ``source``, searched at least as far
        as ``time_s``, the time of the (network) route asked for.

        Alternative weights never exceed link times, so the search can stop at the
        network route's time: short legs explore a small ball only.
        """
        need = time_s * (1.0 + 1e-9) + 1e-9
        limit, pred = self._rows.get(source, (-1.0, None))
        if limit < need:
            limit = max(need, 2.0 * limit)
            _, pred = dijkstra(self.matrices("alternative"), directed=True, indices=source,
                               return_predecessors=True, limit=limit)
            self._rows[source] = (limit, pred.astype(np.int32))
            pred = self._rows[source][1]
        return pred


class _RouteLookups:
    """The look-ups that :class:`RouteTable` and :class:`OnDemandRoutes` share, from each
    one's ``network``, :meth:`time` and :meth:`route_nodes`."""

    def node_path(self, source: int, target: int) -> np.ndarray:
        """Node indices of the route from terminal ``source`` to node ``target``."""
        return self.route_nodes(source, target)[0]

    def _walk_forward(self, succ: np.ndarray, source: int, target: int,
                      time_s: float | None = None) -> np.ndarray:
        """The path from ``source`` along the successors of a backwards search
        (``time_s``: the route's time, when known)."""
        if not math.isfinite(self.time(source, target) if time_s is None else time_s):
            raise ValueError(f"no route from terminal {source} to node {target}")
        return walk_forward(succ, int(source), int(target))

    def _walk(self, pred: np.ndarray, source: int, target: int,
              time_s: float | None = None) -> np.ndarray:
        if not math.isfinite(self.time(source, target) if time_s is None else time_s):
            raise ValueError(f"no route from terminal {source} to node {target}")
        return walk_back(pred, int(source), int(target))

    def route_xyz(self, source: int, target: int) -> np.ndarray:
        """``(m, 3)`` polyline of the route from terminal ``source`` to node ``target``."""
        return self.network.nodes_xyz[self.node_path(source, target)]

    def route_length_m(self, source: int, target: int) -> float:
        """Length of the route polyline."""
        xyz = self.route_xyz(source, target)
        return float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum())


@dataclass(frozen=True)
class RouteTable(_RouteLookups):
    """Shortest-time routes from every terminal to every node, all searched up front.

    Parameters
    ----------
    network
        The network the routes run on.
    time_s
        ``(t, n)`` shortest route time from terminal ``k`` to node ``v``.
    predecessors
        ``(t, n)`` predecessor of ``v`` on the route from terminal ``k`` (-9999: none).
    alternative_predecessors
        ``(t, n)`` predecessors of the *alternative* routes (``None``: searched per
        source when first asked, as far as needed, see :meth:`alternative_node_path`).

    The arrays are read-only. The other kind of table, :class:`OnDemandRoutes`, searches
    each source when a route from it is first asked for.

    Notes
    -----
    Alternative routes minimise link times with the vertical part weighted by
    :data:`ALTERNATIVE_VERTICAL_WEIGHT`. Layers force height steps that relevelling
    later removes, so these routes, which care less about height changes, are often
    faster once relevelled.
    """

    network: ControlNetwork
    time_s: np.ndarray
    predecessors: np.ndarray
    alternative_predecessors: np.ndarray | None = None
    #: The alternative routes' searches when none are stored (a cache, else ``None``).
    _alternatives: _GrowingAlternatives | None = field(init=False, default=None, repr=False,
                                                       compare=False)

    #: No search of a dense table is cut at a terminal's limit, none runs backwards: it
    #: answers as an :class:`OnDemandRoutes` made without limits.
    source_limit_s = None
    #: See :attr:`source_limit_s`.
    target_limit_s = None
    #: See :attr:`source_limit_s`.
    line_bound_s = None

    def __post_init__(self) -> None:
        for name in ("time_s", "predecessors", "alternative_predecessors"):
            if getattr(self, name) is not None:
                getattr(self, name).setflags(write=False)
        if self.alternative_predecessors is None:
            object.__setattr__(self, "_alternatives",
                               _GrowingAlternatives(_LinkMatrices(self.network)))

    @classmethod
    def compute(cls, network: ControlNetwork, alternatives: bool = False,
                workers: int | None = None) -> RouteTable:
        """Run Dijkstra from every terminal on the link times.

        ``alternatives=True`` also computes every alternative route now (else each
        source's when first asked). ``workers`` processes share the sources (``None``:
        both cores from :data:`PARALLEL_ABOVE_TERMINALS` terminals on); each source's
        search is the same wherever it runs.
        """
        sources = np.arange(network.n_terminals)
        if workers is None:
            workers = min(os.cpu_count() or 1, 2) \
                if len(sources) >= PARALLEL_ABOVE_TERMINALS else 1
        times, pred = _dijkstra(network.matrix("time_s"), sources, workers)
        alt = None
        if alternatives:
            _, alt = _dijkstra(_alternative_matrix(network), sources, workers)
        return cls(network, times, pred, alt)

    def backwards(self, target: int) -> bool:
        """Whether routes into terminal ``target`` are searched backwards (never here)."""
        return False

    def within_source_limit(self, source: int, target: int) -> bool:
        """Whether the route to ``target`` comes from ``source``'s own search (always)."""
        return True

    def row(self, source: int, target: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Route times and predecessors from terminal ``source`` to every node."""
        return self.time_s[source], self.predecessors[source]

    def time(self, source: int, target: int) -> float:
        """Shortest route time from terminal ``source`` to node ``target``."""
        return float(self.time_s[source][target])

    def route_nodes(self, source: int, target: int) -> tuple[np.ndarray, float]:
        """:meth:`node_path` and :meth:`time` of the route, from one look-up."""
        times, pred = self.row(source, target)
        t = float(times[target])
        return self._walk(pred, source, target, t), t

    def alternative_node_path(self, source: int, target: int) -> np.ndarray:
        """Node indices of the alternative route from terminal ``source`` to ``target``."""
        if self.alternative_predecessors is not None:
            return self._walk(self.alternative_predecessors[source], source, target)
        return self._walk(self._alternatives.predecessors(source, self.time(source, target)),
                          source, target)

    def prepare(self) -> None:
        """Make the link matrix that the alternative searches use now, if any (before
        forking workers: they share it instead of each making its own)."""
        if self._alternatives is not None:
            self._alternatives.matrices("alternative")

    @property
    def terminal_time_s(self) -> np.ndarray:
        """``(t, t)`` route times between terminals (``inf`` where unreachable)."""
        return self.time_s[:, : self.network.n_terminals]


class OnDemandRoutes(_RouteLookups):
    """Shortest-time routes from the terminals, each source searched when a route from it
    is first asked for (Dijkstra, as far as the route needs).

    Parameters
    ----------
    network
        The network the routes run on.
    source_limit_s
        ``(t,)`` time limit of each source's search (``inf``: the whole network; ``None``:
        all ``inf``). A route to a target within the limit comes from the search cut at
        the limit, any other from a search cut just beyond the target
        (:meth:`search_limit`), so every route is a function of its source and target
        alone, wherever and whenever it is asked for.
    line_bound_s
        ``(t, t)`` straight-line bound of the route times
        (:func:`mctp.geometry.routes.near_routes.straight_time_s`), where searches beyond a
        source's limit start.
    target_limit_s
        ``None`` or ``(t,)``: a route *into* terminal ``j`` with a finite
        ``target_limit_s[j]`` comes from a search backwards from ``j`` (on the reversed
        links) cut at that limit, as :attr:`source_limit_s` does forwards (cut just beyond
        the source when it lies beyond, :meth:`target_search_limit`). Sparse flight data
        routes the legs into stations so: one search per station serves every task that
        returns to it, where a search from each task would have to reach as far as its
        nearest stations.

    The limits are copied; their owner may raise them (sparse flight data writes the
    limits its searches found back). The table keeps the last :data:`ON_DEMAND_ROWS`
    searches, the limit each route was searched with and the link matrices: caches that
    fill as routes are asked for, and that change no answer. Alternative routes are as
    in :class:`RouteTable`.
    """

    #: An on-demand table stores no alternative routes: they are searched when asked for.
    alternative_predecessors = None

    def __init__(self, network: ControlNetwork, source_limit_s: np.ndarray | None = None,
                 line_bound_s: np.ndarray | None = None,
                 target_limit_s: np.ndarray | None = None) -> None:
        self.network = network
        self.source_limit_s = (None if source_limit_s is None
                               else np.array(source_limit_s, dtype=float))
        self.line_bound_s = line_bound_s
        self.target_limit_s = (None if target_limit_s is None
                               else np.array(target_limit_s, dtype=float))
        self._matrix = _LinkMatrices(network)
        self._rows: OrderedDict = OrderedDict()  # the kept searches, least recently used first
        self._limits: dict = {}  # the search limit of each route asked for
        self._alternatives = _GrowingAlternatives(self._matrix)

    def backwards(self, target: int) -> bool:
        """Whether routes into terminal ``target`` are searched backwards from it."""
        return (self.target_limit_s is not None and target < len(self.target_limit_s)
                and math.isfinite(self.target_limit_s[target]))

    def search_to(self, target: int, limit: float, alternative: bool = False
                  ) -> tuple[np.ndarray, np.ndarray] | np.ndarray:
        """Route times to terminal ``target`` from every node and each node's successor
        on its route, searched backwards up to ``limit`` (``alternative``: the alternative
        routes' successors alone); kept as :meth:`search` keeps its searches."""
        key = (int(target), float(limit), "to", *(("alternative",) if alternative else ()))
        found = self._recall(key)
        if found is None:
            times, succ = dijkstra(self._matrix("alternative_to" if alternative else "to"),
                                   directed=True, indices=key[0], return_predecessors=True,
                                   limit=key[1])
            found = self._keep(key, succ.astype(np.int32) if alternative
                               else (times, succ.astype(np.int32)))
        return found

    def _alternative_kept(self, key: tuple, node: int) -> np.ndarray | None:
        """The kept alternative search ``key`` (predecessors, or successors backwards)
        when it reaches ``node`` (a search kept cut short of its limit, see
        :meth:`search_many`, may not), else ``None`` (dropped: run it again in full)."""
        found = self._recall(key)
        if found is not None and found[node] < 0 and node != key[0]:
            del self._rows[key]
            return None
        return found

    def _alternative_search(self, key: tuple, node: int, time_s: float) -> np.ndarray:
        """Run the alternative search ``key`` (``(terminal, limit, ["to",]
        "alternative")``) cut just beyond the route time ``time_s`` to ``node`` (no
        alternative route is slower, :func:`_alternative_matrix`), in full when that
        falls short of ``node``, and keep it as the search at its limit (as
        :meth:`search_many` keeps cut searches): the same alternative route to ``node``,
        and to every node it reaches."""
        limit = key[1]
        matrix = self._matrix("alternative_to" if "to" in key[2:] else "alternative")
        cut = min(limit, time_s * (1.0 + 1e-9) + 1e-9) if math.isfinite(time_s) else limit
        while True:
            _, pred = dijkstra(matrix, directed=True, indices=key[0],
                               return_predecessors=True, limit=cut)
            if cut >= limit or pred[node] >= 0 or node == key[0]:
                return self._keep(key, pred.astype(np.int32))
            cut = limit

    def search_many_to(self, targets, limit, alternative: bool = False,
                       cut: float | None = None) -> None:
        """:meth:`search_to` for several targets in one call (``limit``: one for all, or
        one per target; ``cut``: the searches cut there, see :meth:`search_many`)."""
        tag = ("to", "alternative") if alternative else ("to",)
        self._search_batch(_per_terminal(targets, limit), "alternative_to" if alternative
                           else "to", tag, alternative, cut)

    def target_search_limit(self, source: int, target: int) -> float:
        """:meth:`search_limit` of a route searched backwards from ``target``: the
        target's limit when its search reaches ``source``, else the ladder above it."""
        limit = float(self.target_limit_s[target])
        key = (source, target, limit, "to")
        found = self._limits.get(key)
        if found is None:
            found = self._limits[key] = self._target_search_limit(source, target, limit)
        return found

    def _target_search_limit(self, source: int, target: int, limit: float) -> float:
        return self._reaching_limit(source, target, limit,
                                    lambda lim: self._reaches(target, source, lim, True))

    def search(self, source: int, limit: float = math.inf) -> tuple[np.ndarray, np.ndarray]:
        """Route times and predecessors from terminal ``source``, searched up to ``limit``
        (``inf`` beyond it); the table keeps the last :data:`ON_DEMAND_ROWS`."""
        key = (int(source), float(limit))
        found = self._recall(key)
        if found is None:
            times, pred = dijkstra(self._matrix("time_s"), directed=True, indices=key[0],
                                   return_predecessors=True, limit=key[1])
            found = self._keep(key, (times, pred.astype(np.int32)))
        return found

    def search_many(self, sources, limit, alternative: bool = False,
                    cut: float | None = None) -> None:
        """Run the searches of ``sources`` cut at ``limit`` (of the alternative routes with
        ``alternative``) in one call and keep them, as :meth:`search` would one by one.

        ``limit`` is one for all sources, or one per source (then with ``cut``). ``cut``
        (at most each limit): run the searches cut there instead and keep them as the
        searches at their limits. They hold the same route to every node they reach: a
        Dijkstra search cut earlier scans the same nodes in the same order up to its cut
        (checked on the real-scale and virtual cities: the same times and predecessors
        to the bit). The caller cuts them beyond every route that is asked for
        (:func:`mctp.geometry.legs.sparse_legs.search_jobs`; alternative routes are never
        slower than the routes, :func:`_alternative_matrix`); an alternative route asked
        for beyond the cut runs the full search (:meth:`alternative_node_path`).
        """
        tag = ("alternative",) if alternative else ()
        self._search_batch(_per_terminal(sources, limit), "alternative" if alternative
                           else "time_s", tag, alternative, cut)

    def _search_batch(self, searches: list[tuple[int, float]], matrix: str, tag: tuple,
                      alternative: bool, cut: float | None = None) -> None:
        """One Dijkstra call over the ``(terminal, limit)`` ``searches`` not kept yet, on
        link matrix ``matrix``, cut at their limit (one for all) or at ``cut`` (at most
        each limit, see :meth:`search_many`); each row is kept under
        ``(terminal, limit, *tag)`` (only its predecessors or successors for the
        alternative routes)."""
        todo = [(k, limit) for k, limit in searches if (k, limit, *tag) not in self._rows]
        if not todo:
            return
        lowest = min(limit for _, limit in todo)
        if cut is None and any(limit != lowest for _, limit in todo):
            raise ValueError("searches with different limits run in one call need a cut")
        times, pred = dijkstra(self._matrix(matrix), directed=True,
                               indices=[k for k, _ in todo], return_predecessors=True,
                               limit=float(lowest if cut is None else min(cut, lowest)))
        times, pred = times.reshape(len(todo), -1), pred.reshape(len(todo), -1)
        for r, (k, limit) in enumerate(todo):
            self._keep((k, limit, *tag), pred[r].astype(np.int32) if alternative
                       else (times[r], pred[r].astype(np.int32)))

    def prepare(self) -> None:
        """Make the link matrices that on-demand searches use now (before forking
        workers: they share them instead of each making its own)."""
        names = ["time_s", "alternative"]
        if self.target_limit_s is not None:
            names += ["to", "alternative_to"]
        for name in names:
            self._matrix(name)

    def _recall(self, key: tuple):
        rows = self._rows
        if key in rows:
            rows.move_to_end(key)
            return rows[key]
        return None

    def _keep(self, key: tuple, value):
        rows = self._rows
        rows[key] = value
        while len(rows) > ON_DEMAND_ROWS:
            rows.popitem(last=False)
        return value

    def discard(self, terminal: int, limit: float, backwards: bool = False) -> None:
        """Drop the kept search from ``terminal`` (``backwards``: to it) at ``limit``."""
        self._rows.pop((int(terminal), float(limit), *(("to",) if backwards else ())), None)

    def forget(self, terminal: int, backwards: bool = False) -> None:
        """Drop the searches kept from ``terminal`` (``backwards``: to it)."""
        for key in [key for key in self._rows
                    if key[0] == terminal and ("to" in key[2:]) == backwards]:
            del self._rows[key]

    def search_limit(self, source: int, target: int) -> float:
        """The limit that the route from ``source`` to ``target`` is searched with.

        The source's limit when its search reaches ``target``; else the first of the
        limits ``2 ** (i / 4)`` s above both it and :data:`ON_DEMAND_LIMIT_FACTOR` times
        the straight-line bound (``line_bound_s``) plus :data:`ON_DEMAND_LIMIT_PLUS_S`,
        doubled until the search reaches ``target``. It depends on the two terminals and
        the source's limit alone, and rounding to the ladder lets legs from one source
        share searches.
        """
        if self.source_limit_s is None:
            return math.inf
        limit = float(self.source_limit_s[source])
        key = (source, target, limit)
        found = self._limits.get(key)
        if found is None:
            found = self._limits[key] = self._search_limit(source, target, limit)
        return found

    def _search_limit(self, source: int, target: int, limit: float) -> float:
        return self._reaching_limit(source, target, limit,
                                    lambda lim: self._reaches(source, target, lim, False))

    def probe(self, terminals, cut: float, backwards: bool = False) -> None:
        """Run the searches from ``terminals`` (``backwards``: into them) cut at ``cut``
        in one call and keep them as *probes*, searches kept for the routes they reach.

        A route that a probe reaches is the route of every search from its terminal
        that reaches its node: a Dijkstra search cut earlier or later scans the same
        nodes in the same order up to the nearer cut (checked to the bit on the
        real-scale and virtual cities, ``tests/geometry/legs/test_on_demand_batch.py``). So
        a probe tells the route, its time and which limits of the ladder
        (:meth:`search_limit`) reach it, and one that falls short tells that no limit
        up to its cut does. Routes are looked up as before (:meth:`route_nodes`,
        :meth:`time`); they cost no search of their own when a probe reaches them
        (:func:`mctp.geometry.legs.sparse_legs.probe_pairs` runs the probes of the legs
        built on demand, several terminals a call).
        """
        self._search_batch(_per_terminal(terminals, cut), "to" if backwards else "time_s",
                           _PROBE_TAGS[backwards], False)

    def probed(self, terminal: int, node: int, backwards: bool = False
               ) -> tuple[tuple[np.ndarray, np.ndarray] | None, float]:
        """The kept probe of ``terminal`` (``backwards``: into it) that reaches ``node``
        (``None``: none does) and the farthest cut of its probes (-1: none is kept)."""
        tag, widest = _PROBE_TAGS[backwards], -1.0
        for key, row in self._rows.items():
            if key[0] == terminal and key[2:] == tag:
                if np.isfinite(row[0][node]):
                    return row, key[1]
                widest = max(widest, key[1])
        return None, widest

    def _reaches(self, terminal: int, node: int, limit: float, backwards: bool) -> bool:
        """Whether the search from ``terminal`` (``backwards``: into it) cut at ``limit``
        reaches ``node``: told by a kept probe (:meth:`probe`) when one tells, else
        searched."""
        row, widest = self.probed(terminal, node, backwards)
        if row is not None:  # the route's time: the search reaches it from that limit on
            return bool(row[0][node] <= limit)
        if widest >= limit:
            return False
        found = self.search_to(terminal, limit) if backwards else self.search(terminal, limit)
        return bool(np.isfinite(found[0][node]))

    def _route_row(self, terminal: int, node: int, limit: float, backwards: bool
                   ) -> tuple[np.ndarray, np.ndarray]:
        """Times and predecessors (``backwards``: successors) of the search from
        ``terminal`` (into it) cut at ``limit``, or of a kept probe that reaches
        ``node``: the same route to it (:meth:`probe`)."""
        if ((terminal, limit, "to") if backwards else (terminal, limit)) not in self._rows:
            row, _ = self.probed(terminal, node, backwards)
            if row is not None:
                return row
        return self.search_to(terminal, limit) if backwards else self.search(terminal, limit)

    def _reaching_limit(self, source: int, target: int, limit: float, reaches) -> float:
        """``limit`` when ``reaches(limit)`` (the route source -> target is found by a
        search cut there), else the first limit that reaches it on the ladder: at least
        :data:`ON_DEMAND_LIMIT_FACTOR` times the straight-line bound plus
        :data:`ON_DEMAND_LIMIT_PLUS_S`, rounded up to a quarter power of two, then
        doubled (``inf`` past 1e7 s). A limit below the straight-line bound cannot
        reach ``target`` (no route is faster than the bound), so no search is run to
        find that out: a leg built on demand beyond its source's limit costs one
        search instead of two."""
        if math.isinf(limit) or (not self._below_bound(source, target, limit)
                                 and reaches(limit)):
            return limit
        limit = self.ladder_start(source, target, limit)
        while not math.isinf(limit):
            if reaches(limit):
                return limit
            limit = 2.0 * limit if limit < 1e7 else math.inf
        return limit

    def ladder_start(self, source: int, target: int, limit: float) -> float:
        """The first limit of the ladder of :meth:`_reaching_limit` above ``limit``, the
        terminal's own limit, for the route ``source -> target`` (no search needed)."""
        if self.line_bound_s is not None:
            limit = max(limit, ON_DEMAND_LIMIT_FACTOR * float(self.line_bound_s[source, target])
                        + ON_DEMAND_LIMIT_PLUS_S)
        return 2.0 ** (math.ceil(4.0 * math.log2(max(limit, 1.0))) / 4.0)

    def _below_bound(self, source: int, target: int, limit: float) -> bool:
        """Whether ``limit`` is below the straight-line bound of ``source -> target``
        (with a relative margin of 1e-6 for the rounding of the routes' times)."""
        return (self.line_bound_s is not None
                and float(self.line_bound_s[source, target]) * (1.0 - 1e-6) > limit)

    def within_source_limit(self, source: int, target: int) -> bool:
        """Whether the route to ``target`` comes from ``source``'s own search (always, but
        with source limits for targets beyond the limit; backwards likewise)."""
        if self.backwards(target):
            return self.target_search_limit(source, target) == float(
                self.target_limit_s[target])
        if self.source_limit_s is None:
            return True
        return self.search_limit(source, target) == float(self.source_limit_s[source])

    def row(self, source: int, target: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Route times and predecessors from terminal ``source`` to every node, of the
        search that serves ``target`` (see the class; ``None``: the full search)."""
        if target is None:
            return self.search(source, math.inf)
        return self._route_row(source, target, self.search_limit(source, target), False)

    def time(self, source: int, target: int) -> float:
        """Shortest route time from terminal ``source`` to node ``target``."""
        if self.backwards(target):
            return float(self._into(source, target)[0][source])
        return float(self.row(source, target)[0][target])

    def _into(self, source: int, target: int) -> tuple[np.ndarray, np.ndarray]:
        """Times and successors of the backwards search from ``target`` that serves the
        route from ``source``."""
        return self._route_row(target, source, self.target_search_limit(source, target), True)

    def alternative_node_path(self, source: int, target: int) -> np.ndarray:
        """Node indices of the alternative route from terminal ``source`` to ``target``."""
        if self.backwards(target):
            key = (int(target), float(self.target_search_limit(source, target)), "to",
                   "alternative")
            succ = self._alternative_kept(key, int(source))
            if succ is None:
                succ = self._alternative_search(key, int(source), self.time(source, target))
            return self._walk_forward(succ, source, target)
        if self.source_limit_s is not None:
            # alternative weights never exceed link times: the route's own limit suffices
            key = (int(source), self.search_limit(source, target), "alternative")
            pred = self._alternative_kept(key, int(target))
            if pred is None:
                pred = self._alternative_search(key, int(target), self.time(source, target))
            return self._walk(pred, source, target)
        return self._walk(self._alternatives.predecessors(source, self.time(source, target)),
                          source, target)

    def route_nodes(self, source: int, target: int) -> tuple[np.ndarray, float]:
        """:meth:`node_path` and :meth:`time` of the route, from one look-up."""
        if self.backwards(target):
            times, succ = self._into(source, target)
            t = float(times[source])
            return self._walk_forward(succ, source, target, t), t
        times, pred = self.row(source, target)
        t = float(times[target])
        return self._walk(pred, source, target, t), t


def _per_terminal(terminals, limit) -> list[tuple[int, float]]:
    """``(terminal, limit)`` pairs: ``limit`` one for all ``terminals``, or one each."""
    terminals = [int(k) for k in terminals]
    if np.ndim(limit) == 0:
        return [(k, float(limit)) for k in terminals]
    return [(k, float(x)) for k, x in zip(terminals, limit, strict=True)]


#: Searches an :class:`OnDemandRoutes` keeps (the least recently used go first).
ON_DEMAND_ROWS = 64

#: The tags of the keys :meth:`OnDemandRoutes.probe` keeps its searches under (by
#: ``backwards``).
_PROBE_TAGS = {False: ("probe",), True: ("to", "probe")}

#: A route beyond its source's limit is searched up to this factor times its
#: straight-line bound plus :data:`ON_DEMAND_LIMIT_PLUS_S` (rounded up, see
#: :meth:`OnDemandRoutes.search_limit`); route times exceed the bound by about 1% + 1.5 s
#: on the real-scale city (as :data:`mctp.geometry.routes.near_routes.FIRST_LIMIT_FACTOR`).
ON_DEMAND_LIMIT_FACTOR = 1.05
#: See :data:`ON_DEMAND_LIMIT_FACTOR`.
ON_DEMAND_LIMIT_PLUS_S = 3.0

#: :meth:`RouteTable.compute` splits its sources over processes from this many on.
PARALLEL_ABOVE_TERMINALS = 300

_WORKER_MATRIX = None


def _dijkstra_chunk(sources: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    times, pred = dijkstra(_WORKER_MATRIX, directed=True, indices=sources,
                           return_predecessors=True)
    return times, pred.astype(np.int32)


def _dijkstra(matrix, sources: np.ndarray, workers: int) -> tuple[np.ndarray, np.ndarray]:
    """Route times and predecessors from ``sources``, on ``workers`` forked processes."""
    global _WORKER_MATRIX
    if workers <= 1 or len(sources) < 2 or not fork_pool_allowed():
        times, pred = dijkstra(matrix, directed=True, indices=sources,
                               return_predecessors=True)
        return times, pred.astype(np.int32)
    chunks = np.array_split(sources, 2 * workers)
    _WORKER_MATRIX = matrix
    try:
        with mp.get_context("fork").Pool(workers) as pool, while_workers_run():
            parts = pool.map(_dijkstra_chunk, chunks)
    finally:
        _WORKER_MATRIX = None
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def _alternative_matrix(network: ControlNetwork):
    """The links weighted by ``max(ground / v_h, w * time)``, ``w`` the vertical weight.

    A link's time is ``max(ground / v_h, vertical time)``, so this is the time with its
    vertical part alone scaled by :data:`ALTERNATIVE_VERTICAL_WEIGHT`.
    """
    src, dst = network.link_endpoints()
    x, y = (np.ascontiguousarray(network.nodes_xyz[:, axis]) for axis in (0, 1))
    horizontal = _horizontal_time(network, np.hypot(x[dst] - x[src], y[dst] - y[src]))
    links = network.matrix("time_s")
    data = np.maximum(np.maximum(horizontal, ALTERNATIVE_VERTICAL_WEIGHT * network.time_s),
                      1e-9)
    # the links' own index arrays, shared with the time-weighted matrix
    return sp.csr_matrix((data, links.indices, links.indptr), shape=links.shape)


def _horizontal_time(network: ControlNetwork, ground: np.ndarray) -> np.ndarray:
    """Per link, the horizontal part ``ground / v_h`` of its time.

    The network does not store the speed limits; ``v_h`` is the largest ground speed
    that any link's time implies (links whose time is horizontal-bound have it).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        speed = np.where(network.time_s > 0, ground / network.time_s, 0.0)
    v_h = float(speed.max()) if len(speed) else 1.0
    return ground / max(v_h, 1e-9)


def relevelled(route_xyz: np.ndarray, segments_clear) -> np.ndarray:
    """The route with its altitude spread evenly along the ground track where that is clear.

    Over a fixed ground track, spreading a climb or descent evenly over the horizontal
    distance is time-optimal (each link's time is ``max(dxy / v_h, dz / v_up,
    -dz / v_down)`` and the even spread gives every link the same vertical rate), so it
    removes the steps that discrete altitude layers force. Where the even spread would
    break the margin, the vertex that moved most on the first offending link is pinned at
    its network altitude and the two halves are relevelled on their own.

    Parameters
    ----------
    route_xyz
        ``(m, 3)`` route polyline; its ends stay where they are.
    segments_clear
        ``segments_clear(a, b) -> bool array``: which segments keep the margin.
    """
    original = np.asarray(route_xyz, dtype=float)
    xyz = original.copy()
    ground = np.r_[0.0, np.cumsum(np.hypot(*np.diff(original[:, :2], axis=0).T))]
    stack = [(0, len(xyz) - 1)]
    while stack:
        lo, hi = stack.pop()
        if hi - lo < 2 or ground[hi] - ground[lo] <= 0:
            continue
        inner = slice(lo + 1, hi)
        share = (ground[inner] - ground[lo]) / (ground[hi] - ground[lo])
        xyz[inner, 2] = xyz[lo, 2] + (xyz[hi, 2] - xyz[lo, 2]) * share
        ok = segments_clear(xyz[lo:hi], xyz[lo + 1:hi + 1])
        if ok.all():
            continue
        bad = lo + int(np.flatnonzero(~ok)[0])
        ends = [v for v in (bad, bad + 1) if lo < v < hi]
        pin = max(ends, key=lambda v: abs(xyz[v, 2] - original[v, 2]))
        xyz[inner, 2] = original[inner, 2]
        stack += [(lo, pin), (pin, hi)]
    return xyz


def polyline_time_s(xyz: np.ndarray, limits) -> float:
    """Minimum flight time of a polyline under the speed limits alone."""
    from mctp.geometry.flight.kinematics import min_link_time

    d = np.diff(np.asarray(xyz, dtype=float), axis=0)
    return float(min_link_time(np.hypot(d[:, 0], d[:, 1]), d[:, 2], limits).sum())


class RouteRefiner:
    """Local improvement of a route polyline: skip vertices, slide them along outlines.

    Control points lie on the buildings' offset outlines (the footprints buffered by the
    margin plus the corner offset, mitred): at their corners, at points along their
    edges, and above their corners on the roofs. A route through them is refined by
    repeating, until nothing changes or ``rounds`` passes are done:

    - *skip*: drop an inner vertex when the route without it is faster;
    - *slide*: move an inner vertex that lies on an outline edge to the point of that
      edge that minimises the ground length to its two neighbours (closed form, by
      reflection), or a half or a quarter of the way there;
    - *polish*: move each inner vertex up or down towards the height that is best for
      its two segments, as far as they stay clear (relevelling pins a vertex at its
      layer height when the even spread is blocked; the best clear height is often
      between).

    Skips and slides are relevelled (as :func:`relevelled`); every move is kept only
    when every segment keeps the margin (exact prism test) and the speed-limit time
    (:func:`polyline_time_s`) drops. The work is done by the compiled kernels of
    :mod:`mctp.geometry.routes.route_refine`.

    Parameters
    ----------
    outline_edges
        ``(e, 4)`` outline edges ``x0 y0 x1 y1``.
    city
        The buildings (:class:`mctp.geometry.city.buildings.City`).
    margin_m
        Clearance every segment keeps.
    limits
        Speed limits (:class:`mctp.geometry.flight.kinematics.KinematicLimits`).
    rounds
        Passes over the route at most.
    """

    #: A vertex this close (m, horizontally) to an outline edge lies on it.
    ON_EDGE_M = 1e-3

    def __init__(self, outline_edges: np.ndarray, city, margin_m: float, limits,
                 rounds: int = 3):
        self.outline_edges = np.ascontiguousarray(outline_edges, dtype=float).reshape(-1, 4)
        self.margin_m = float(margin_m)
        self.limits = limits
        self.rounds = int(rounds)
        index = city.prism_index(self.margin_m)
        self._cells = index.cells
        self._prisms = index.prisms._replace(margin=self.margin_m)
        self._n_buildings = len(index.roofs)
        self._speeds = Speeds(float(limits.v_horizontal), float(limits.v_up),
                              float(limits.v_down))
        e = self.outline_edges
        self._outline_box = np.column_stack([np.minimum(e[:, 0], e[:, 2]),
                                             np.minimum(e[:, 1], e[:, 3]),
                                             np.maximum(e[:, 0], e[:, 2]),
                                             np.maximum(e[:, 1], e[:, 3])])
        self._reach = float(np.hypot(e[:, 2] - e[:, 0], e[:, 3] - e[:, 1]).max()) \
            if len(e) else 0.0

    @classmethod
    def for_city(cls, city, margin_m: float, corner_offset_m: float, limits,
                 rounds: int = 3) -> RouteRefiner:
        """The refiner for the outlines the control points of
        :func:`mctp.geometry.network.control_network.build_network` lie on (margin plus corner
        offset)."""
        import shapely

        offset = margin_m + corner_offset_m
        footprints = np.array(city.footprints, dtype=object)
        # the outlines that mctp.geometry.network.control_network.offset_vertices puts
        # the corners on (of the footprints simplified by 0.5 m; a multipolygon's parts
        # one after another, as one ring) ...
        corners = shapely.buffer(shapely.simplify(footprints, 0.5), offset,
                                 join_style="mitre", mitre_limit=2.0)
        # ... and rooftop exit points lie on the outline of the unsimplified footprint
        exits = shapely.buffer(footprints, offset, join_style="mitre", mitre_limit=2.0)
        xy_a, ring_a = _exterior_points(corners, by_part=False)
        xy_b, ring_b = _exterior_points(exits, by_part=True)
        return cls(_ring_edges(np.concatenate([xy_a, xy_b]),
                               np.concatenate([ring_a, ring_b + len(corners)])),
                   city, margin_m, limits, rounds)

    @staticmethod
    def time(xyz: np.ndarray, limits) -> float:
        """:func:`polyline_time_s`, compiled."""
        return float(polyline_time(np.ascontiguousarray(xyz, dtype=np.float64),
                                   float(limits.v_horizontal), float(limits.v_up),
                                   float(limits.v_down)))

    def relevel(self, xyz: np.ndarray) -> np.ndarray:
        """:func:`relevelled` with the compiled exact clearance test."""
        return relevel(np.ascontiguousarray(xyz, dtype=np.float64), self._cells, self._prisms)

    def refine(self, xyz: np.ndarray) -> tuple[np.ndarray, float]:
        """The refined polyline and its speed-limit time (never slower than ``xyz``).

        Parameters
        ----------
        xyz
            ``(m, 3)`` collision-free route polyline; its ends stay where they are.
        """
        xyz = np.ascontiguousarray(xyz, dtype=np.float64)
        out, t = refine(xyz, self._near(xyz), self._cells, self._prisms, self._speeds,
                        self.rounds, self.ON_EDGE_M)
        return out, float(t)

    #: Above this many buildings, :meth:`refine` lets vertices slide only along the
    #: outline edges near the route.
    NEAR_FILTER_BUILDINGS = 200

    def _near(self, xyz: np.ndarray) -> np.ndarray:
        """Outline edges that a refinement of ``xyz`` can slide a vertex along.

        Skips stay within the route's vertices' bounding box and a slide moves a vertex
        along an outline edge, so that box grown by the longest edge and the margin holds
        every edge a vertex can lie on. (Clearance is always tested against every
        building, through the city's grid index.)
        """
        if self._n_buildings <= self.NEAR_FILTER_BUILDINGS:
            return self.outline_edges
        grow = self._reach + self.margin_m + 1.0
        lo, hi = xyz[:, :2].min(axis=0) - grow, xyz[:, :2].max(axis=0) + grow
        # the edges whose boxes meet the grown box, in index order
        return edges_meeting(self.outline_edges, self._outline_box, float(lo[0]),
                             float(lo[1]), float(hi[0]), float(hi[1]))


def _exterior_points(polygons: np.ndarray, by_part: bool) -> tuple[np.ndarray, np.ndarray]:
    """The exterior vertices of (multi)polygons, each ring's closing vertex dropped, and
    the ring each belongs to: the polygon's index, or with ``by_part`` its part's (the
    parts numbered in order)."""
    import shapely

    parts, owner = shapely.get_parts(polygons, return_index=True)
    xy, index = shapely.get_coordinates(shapely.get_exterior_ring(parts), return_index=True)
    closing = np.r_[index[1:] != index[:-1], True] if len(index) else np.zeros(0, bool)
    ring = index if by_part else owner[index]
    return xy[~closing], ring[~closing]


def _ring_edges(xy: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """``(e, 4)`` edges ``x0 y0 x1 y1`` of closed rings given as points and ring numbers
    (non-decreasing): each point to the next of its ring, the last back to the first;
    rings of one point have none."""
    if not len(xy):
        return np.zeros((0, 4))
    start = np.r_[True, ring[1:] != ring[:-1]]
    first = np.flatnonzero(start)
    size = np.diff(np.r_[first, len(ring)])
    following = np.arange(1, len(ring) + 1)
    following[first + size - 1] = first  # last point of each ring: back to its first
    keep = np.repeat(size > 1, size)
    return np.column_stack([xy, xy[following]])[keep]


def best_route(routes: RouteTable | OnDemandRoutes, source: int, target: int, segments_clear,
               limits, refiner: RouteRefiner | None = None, alternative: bool | None = None
               ) -> tuple[np.ndarray, float]:
    """The polyline to fly from ``source`` to ``target`` and its speed-limit time.

    The network route is relevelled (:func:`relevelled`). When its time exceeds the
    straight-line bound by more than :data:`REFINE_ABOVE_BOUND`, the alternative route
    of :class:`RouteTable` is relevelled too (unless ``alternative`` is false), and the
    faster of the two is refined by ``refiner`` (when given). The answer is never
    slower than the network route.

    Parameters
    ----------
    routes
        The route table.
    source, target
        Terminal indices.
    segments_clear
        ``segments_clear(a, b) -> bool array``: which segments keep the margin.
    limits
        Speed limits.
    refiner
        Refines the chosen polyline (``None``: no refinement).
    alternative
        Consider the alternative route too (``None``: unless the route is searched beyond
        its source's limit, :meth:`OnDemandRoutes.within_source_limit`: a leg far beyond the
        nearest ones, built on demand, then costs one search instead of two).
    """
    return flown_route(routes, source, target, segments_clear, limits, refiner,
                       alternative)[:2]


_ENDS = np.array([0, -1])


def flown_route(routes: RouteTable | OnDemandRoutes, source: int, target: int,
                segments_clear, limits, refiner: RouteRefiner | None = None,
                alternative: bool | None = None) -> tuple[np.ndarray, float, float]:
    """:func:`best_route` and the speed-limit time of the polyline it returns
    (``polyline_time_s``, or with a refiner ``refiner.time``; :func:`best_route`'s time
    is the network route's own when that is kept)."""
    if alternative is None:
        alternative = routes.within_source_limit(source, target)
    nodes, t = routes.route_nodes(source, target)
    xyz = routes.network.nodes_xyz[nodes]
    timed = polyline_time_s if refiner is None else refiner.time
    if len(xyz) <= 2:
        return xyz, t, timed(xyz, limits)
    straight = timed(xyz[_ENDS], limits)
    candidates = [xyz]
    polish = t > REFINE_ABOVE_BOUND * straight
    if polish and alternative:
        path = routes.network.nodes_xyz[routes.alternative_node_path(source, target)]
        if path.shape != xyz.shape or not np.array_equal(path, xyz):
            candidates.append(path)
    best, best_t, flown_t = xyz, t, None
    for cand in candidates:
        if len(cand) > 2:
            cand = relevelled(cand, segments_clear) if refiner is None else refiner.relevel(cand)
        t_cand = timed(cand, limits)
        if t_cand < best_t - 1e-9:
            best, best_t, flown_t = cand, t_cand, t_cand
    if polish and refiner is not None and len(best) > 2:
        refined, t_refined = refiner.refine(best)
        if t_refined < best_t - 1e-9:  # refine's time is refiner.time of its polyline
            best, best_t, flown_t = refined, t_refined, t_refined
    return best, best_t, timed(best, limits) if flown_t is None else flown_t
