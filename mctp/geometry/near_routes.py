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

import math
import multiprocessing as mp
import os

import numpy as np
from scipy.sparse.csgraph import connected_components, dijkstra

from mctp.errors import InputError
from mctp.geometry.kinematics import KinematicLimits, min_link_time
from mctp.geometry.network import ControlNetwork
from mctp.geometry.process_pool import fork_pool_allowed

#: The first limit of a terminal's search is this factor times the straight-line bound
#: of the terminal it must reach, plus :data:`FIRST_LIMIT_PLUS_S`.
FIRST_LIMIT_FACTOR = 1.5
#: See :data:`FIRST_LIMIT_FACTOR`.
FIRST_LIMIT_PLUS_S = 10.0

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


def ball_search(matrix, source: int, limit: float, n_terminals: int, n_stations: int,
                need: int, station_need: int) -> tuple[np.ndarray, float]:
    """Route times from ``source`` to the terminals within the first limit, doubled from
    ``limit`` until ``need`` terminals and ``station_need`` stations are in the ball.

    Returns
    -------
    times, limit
        ``(t,)`` route times (``inf`` beyond the ball) and the limit that was searched.
    """
    need = min(need, n_terminals - 1)
    station_need = min(station_need, n_stations - (1 if source < n_stations else 0))
    while True:
        times = dijkstra(matrix, directed=True, indices=int(source), limit=limit)
        row = times[:n_terminals]
        found = np.isfinite(row)
        if math.isinf(limit) or (found.sum() - 1 >= need
                                 and found[:n_stations].sum()
                                 - (source < n_stations) >= station_need):
            return row.copy(), float(limit)
        limit = 2.0 * limit if 0.0 < limit < 1e7 else math.inf


_WORKER_JOB: tuple | None = None


def _search_chunk(chunk: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    matrix, limits, t, n_s, need, station_need = _WORKER_JOB
    rows, used = [], []
    for k in chunk:
        row, lim = ball_search(matrix, int(k), float(limits[k]), t, n_s, need, station_need)
        rows.append(row)
        used.append(lim)
    return np.array(rows).reshape(len(chunk), t), np.array(used)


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
