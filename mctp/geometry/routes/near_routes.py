"""The straight-line bound and the search limits of sparse flight data.

Sparse flight data (:meth:`mctp.geometry.legs.flight_data.FlightData.compute`) ranks the
terminals by the straight-line speed-limit time between them (:func:`straight_time_s`,
which no route beats), builds the legs to the nearest with Dijkstra searches cut at a
time limit just beyond the farthest leg each serves (:data:`FIRST_LIMIT_FACTOR`, on the
ladder of :func:`rung_s`), and estimates the others from that bound. It first checks
that every terminal can reach every other (:func:`disconnected_pair`).
"""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import connected_components, dijkstra

from mctp.geometry.flight.kinematics import KinematicLimits, min_link_time
from mctp.geometry.network.control_network import ControlNetwork

#: The first limit of a leg search is this factor times the straight-line bound of the
#: farthest leg it must reach, plus :data:`FIRST_LIMIT_PLUS_S` (route times exceed the
#: bound by about 1% + 1.5 s on the real-scale city; a search that falls short is run
#: again at twice the limit). Tight enough that the searches cover little beyond the
#: legs, loose enough that hardly any falls short.
FIRST_LIMIT_FACTOR = 1.05
#: See :data:`FIRST_LIMIT_FACTOR`.
FIRST_LIMIT_PLUS_S = 3.0

def straight_time_s(xyz: np.ndarray, limits: KinematicLimits) -> np.ndarray:
    """``(t, t)`` speed-limit time of the straight segment between terminals.

    No route between two terminals is faster (a polyline's speed-limit time is at least
    that of its chord), so this bounds every route and leg time from below.
    """
    xyz = np.asarray(xyz, dtype=float)
    d = xyz[None, :, :] - xyz[:, None, :]
    return min_link_time(np.hypot(d[..., 0], d[..., 1]), d[..., 2], limits)


def rung_s(limit: np.ndarray | float) -> np.ndarray:
    """``limit`` rounded up to the ladder ``2 ** (i / 4)`` s (searches with one limit run
    in one call)."""
    return 2.0 ** (np.ceil(4.0 * np.log2(np.maximum(limit, 1.0))) / 4.0)


def disconnected_pair(network: ControlNetwork) -> tuple[int, int] | None:
    """A pair of terminals ``(a, b)`` (indices) where ``a`` cannot reach ``b``, or ``None``
    when every terminal can reach every other.

    All terminals reach each other exactly when they lie in one strongly connected
    component of the network; one of the pair lies outside the largest one.
    """
    t = network.n_terminals
    if t < 2:
        return None
    _, labels = connected_components(network.matrix("time_s"), directed=True,
                                     connection="strong")
    terminal = labels[:t]
    if (terminal == terminal[0]).all():
        return None
    values, counts = np.unique(terminal, return_counts=True)
    main = values[np.argmax(counts)]
    k = int(np.flatnonzero(terminal != main)[0])
    j = int(np.flatnonzero(terminal == main)[0])
    reach = dijkstra(network.matrix("time_s"), directed=True, indices=k, limit=np.inf)
    return (k, j) if not np.isfinite(reach[j]) else (j, k)
