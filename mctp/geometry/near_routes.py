"""Route times from each terminal to its nearest terminals, for sparse flight data.

Sparse flight data (:meth:`mctp.geometry.flight_data.FlightData.compute`) needs, for
every terminal, the route times to its nearest terminals and stations, not to every
node of the network. Each terminal's Dijkstra is therefore cut at a time limit (it
searches the ball around the terminal): the limit starts from the straight-line bound of
the ``need``-th nearest terminal and doubles until the ball holds ``need`` terminals and
``station_need`` stations. Route times beyond the ball stay ``inf``; sparse flight data
estimates those legs from the straight-line bound (:func:`straight_time_s`), which no
route beats.
"""

from __future__ import annotations

import multiprocessing as mp
import os

import numpy as np
from scipy.sparse.csgraph import connected_components, dijkstra

from mctp.errors import InputError
from mctp.geometry.kinematics import KinematicLimits, min_link_time
from mctp.geometry.network import ControlNetwork
from mctp.geometry.process_pool import fork_pool_allowed

#: The first limit of a terminal's search is this factor times the straight-line bound
#: of the terminal it must reach, plus :data:`FIRST_LIMIT_PLUS_S` (route times exceed
#: the bound by about 1% + 1.5 s on the real-scale city; a ball that falls short is
#: searched again at twice the limit).
FIRST_LIMIT_FACTOR = 1.15
#: See :data:`FIRST_LIMIT_FACTOR`.
FIRST_LIMIT_PLUS_S = 5.0

#: :func:`near_route_times` searches on several processes from this many terminals on.
PARALLEL_ABOVE_TERMINALS = 300


def straight_time_s(xyz: np.ndarray, limits: KinematicLimits) -> np.ndarray:
    """``(t, t)`` speed-limit time of the straight segment between terminals.

    No route between two terminals is faster (a polyline's speed-limit time is at least
    that of its chord), so this bounds every route and leg time from below.
    """
    xyz = np.asarray(xyz, dtype=float)
    d = xyz[None, :, :] - xyz[:, None, :]
    return min_link_time(np.hypot(d[..., 0], d[..., 1]), d[..., 2], limits)


def first_limit_s(bound: np.ndarray, n_stations: int, need: int, station_need: int
                  ) -> np.ndarray:
    """``(t,)`` first search limit of each terminal (see :data:`FIRST_LIMIT_FACTOR`)."""
    t = bound.shape[0]
    off = np.where(np.eye(t, dtype=bool), np.inf, bound)
    reach = np.zeros(t)
    if need > 0 and t > 1:
        reach = np.partition(off, min(need, t - 1) - 1, axis=1)[:, min(need, t - 1) - 1]
    if station_need > 0 and n_stations > 1:
        s = min(station_need, n_stations - 1)
        stations = np.partition(off[:, :n_stations], s - 1, axis=1)[:, s - 1]
        reach = np.maximum(reach, np.where(np.isfinite(stations), stations, 0.0))
    return FIRST_LIMIT_FACTOR * reach + FIRST_LIMIT_PLUS_S


def rung_s(limit: np.ndarray | float) -> np.ndarray:
    """``limit`` rounded up to the ladder ``2 ** (i / 4)`` s (searches with one limit run
    in one call)."""
    return 2.0 ** (np.ceil(4.0 * np.log2(np.maximum(limit, 1.0))) / 4.0)


def ball_searches(matrix, sources: np.ndarray, limits: np.ndarray, n_terminals: int,
                  n_stations: int, need: int, station_need: int
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Route times from each of ``sources`` to the terminals of its ball.

    Each source's search starts at its limit (rounded up to the ladder of
    :func:`rung_s`) and doubles until ``need`` terminals and ``station_need`` stations
    are in the ball; sources with the same limit are searched in one call.

    Returns
    -------
    times, limits
        ``(len(sources), t)`` route times (``inf`` beyond the ball) and the limits.
    """
    sources = np.asarray(sources, dtype=np.int64)
    rows = np.full((len(sources), n_terminals), np.inf)
    used = rung_s(np.asarray(limits, dtype=float))
    need = min(need, n_terminals - 1)
    own_station = sources < n_stations
    station_need_of = np.minimum(station_need, n_stations - own_station)
    pending = np.arange(len(sources))
    while len(pending):
        keep = []
        for limit in np.unique(used[pending]):
            group = pending[used[pending] == limit]
            found = dijkstra(matrix, directed=True, indices=sources[group],
                             limit=float(limit))[:, :n_terminals].reshape(len(group), -1)
            reached = np.isfinite(found)
            done = ((reached.sum(axis=1) - 1 >= need)
                    & (reached[:, :n_stations].sum(axis=1) - own_station[group]
                       >= station_need_of[group])) | np.isinf(limit)
            rows[group[done]] = found[done]
            keep.append(group[~done])
        pending = np.concatenate(keep) if keep else pending[:0]
        used[pending] = np.where(used[pending] < 1e7, 2.0 * used[pending], np.inf)
    return rows, used


_WORKER_JOB: tuple | None = None


def _search_chunk(chunk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    matrix, limits, t, n_s, need, station_need = _WORKER_JOB
    return ball_searches(matrix, chunk, limits[chunk], t, n_s, need, station_need)


def near_route_times(network: ControlNetwork, bound: np.ndarray, n_stations: int, need: int,
                     station_need: int, workers: int | None = None
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Route times from every terminal to the terminals of its ball (see the module).

    Parameters
    ----------
    network
        The control network (terminals first, stations before tasks).
    bound
        ``(t, t)`` straight-line bound (:func:`straight_time_s`).
    n_stations
        Terminals ``0 .. n_stations - 1`` are stations.
    need, station_need
        Terminals and stations each ball must hold (besides its centre).
    workers
        Processes (``None``: both cores from :data:`PARALLEL_ABOVE_TERMINALS` terminals
        on); each terminal's search is the same wherever it runs.

    Returns
    -------
    times, limit_s
        ``(t, t)`` route times (``inf`` beyond each ball) and ``(t,)`` each ball's limit.
    """
    global _WORKER_JOB
    t = network.n_terminals
    limits = first_limit_s(bound, n_stations, need, station_need)
    matrix = network.matrix("time_s")
    if workers is None:
        workers = min(os.cpu_count() or 1, 2) if t >= PARALLEL_ABOVE_TERMINALS else 1
    sources = np.arange(t)
    _WORKER_JOB = (matrix, limits, t, n_stations, need, station_need)
    try:
        if workers > 1 and t > 1 and fork_pool_allowed():
            chunks = np.array_split(sources, 8 * workers)
            with mp.get_context("fork").Pool(workers) as pool:
                parts = pool.map(_search_chunk, chunks)
        else:
            parts = [_search_chunk(sources)]
    finally:
        _WORKER_JOB = None
    return np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])


def check_connected(network: ControlNetwork, source: str) -> None:
    """Raise :class:`InputError` unless every terminal can reach every other.

    All terminals reach each other exactly when they lie in one strongly connected
    component of the network; the message names a terminal outside the largest one.
    """
    t = network.n_terminals
    if t < 2:
        return
    _, labels = connected_components(network.matrix("time_s"), directed=True,
                                     connection="strong")
    terminal = labels[:t]
    if (terminal == terminal[0]).all():
        return
    values, counts = np.unique(terminal, return_counts=True)
    main = values[np.argmax(counts)]
    k = int(np.flatnonzero(terminal != main)[0])
    j = int(np.flatnonzero(terminal == main)[0])
    reach = dijkstra(network.matrix("time_s"), directed=True, indices=k, limit=np.inf)
    a, b = (k, j) if not np.isfinite(reach[j]) else (j, k)
    ids = network.terminal_ids
    raise InputError(f"{source}: no collision-free route from '{ids[a]}' to '{ids[b]}' on "
                     f"the control network (is one of them boxed in?)")
