"""Shortest-time routes on the control network (one Dijkstra per source, scipy)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse.csgraph import dijkstra

from mctp.geometry.network import ControlNetwork


@dataclass(frozen=True)
class RouteTable:
    """Shortest-time routes from every terminal to every node.

    Parameters
    ----------
    network
        The network the routes run on.
    time_s
        ``(t, n)`` shortest route time from terminal ``k`` to node ``v``.
    predecessors
        ``(t, n)`` predecessor of ``v`` on the route from terminal ``k`` (-9999: none).
    """

    network: ControlNetwork
    time_s: np.ndarray
    predecessors: np.ndarray

    def __post_init__(self) -> None:
        for name in ("time_s", "predecessors"):
            getattr(self, name).setflags(write=False)

    @classmethod
    def compute(cls, network: ControlNetwork) -> RouteTable:
        """Run Dijkstra from every terminal on the link times."""
        times, pred = dijkstra(network.matrix("time_s"), directed=True,
                               indices=np.arange(network.n_terminals), return_predecessors=True)
        return cls(network, times, pred.astype(np.int32))

    @property
    def terminal_time_s(self) -> np.ndarray:
        """``(t, t)`` route times between terminals (``inf`` where unreachable)."""
        return self.time_s[:, : self.network.n_terminals]

    def node_path(self, source: int, target: int) -> np.ndarray:
        """Node indices of the route from terminal ``source`` to node ``target``."""
        if not np.isfinite(self.time_s[source, target]):
            raise ValueError(f"no route from terminal {source} to node {target}")
        pred = self.predecessors[source]
        path = [target]
        while path[-1] != source:
            path.append(int(pred[path[-1]]))
        return np.array(path[::-1], dtype=np.int64)

    def route_xyz(self, source: int, target: int) -> np.ndarray:
        """``(m, 3)`` polyline of the route from terminal ``source`` to node ``target``."""
        return self.network.nodes_xyz[self.node_path(source, target)]

    def route_length_m(self, source: int, target: int) -> float:
        """Length of the route polyline."""
        xyz = self.route_xyz(source, target)
        return float(np.linalg.norm(np.diff(xyz, axis=0), axis=1).sum())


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
    from mctp.geometry.kinematics import min_link_time

    d = np.diff(np.asarray(xyz, dtype=float), axis=0)
    return float(min_link_time(np.hypot(d[:, 0], d[:, 1]), d[:, 2], limits).sum())


def best_route(routes: RouteTable, source: int, target: int, segments_clear, limits
               ) -> tuple[np.ndarray, float]:
    """The network route from ``source`` to ``target``, relevelled where that is faster.

    Returns the polyline and its speed-limit time, never slower than the network route.
    ``segments_clear(a, b)`` tells which straight segments keep the safety margin.
    """
    xyz = routes.route_xyz(source, target)
    t = float(routes.time_s[source, target])
    if len(xyz) <= 2:
        return xyz, t
    better = relevelled(xyz, segments_clear)
    t_better = polyline_time_s(better, limits)
    if t_better < t - 1e-9:
        return better, t_better
    return xyz, t
