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
