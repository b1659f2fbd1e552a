"""Granular neighbourhoods: the nearest tasks and stations of each task."""

from __future__ import annotations

from collections import namedtuple

import numpy as np
from numba import njit

#: The granular neighbourhoods of a search: ``tasks`` ``(n, k)`` the nearest other tasks
#: of each task (terminals, -1 where none; :func:`granular_neighbours`) and ``stations``
#: ``(n, ks)`` its nearest stations (:func:`station_neighbours`).
Neighbours = namedtuple("Neighbours", ["tasks", "stations"])


@njit(cache=True)
def all_neighbours(m, n):
    """Every other task as a neighbour of each task (the complete neighbourhoods)."""
    near = np.empty((n, max(n - 1, 1)), dtype=np.int64)
    near[:] = -1
    for a in range(n):
        c = 0
        for b in range(n):
            if b != a:
                near[a, c] = m + b
                c += 1
    return near


@njit(cache=True)
def all_stations(m, n):
    """Every station as a neighbour of each task."""
    near = np.empty((n, m), dtype=np.int64)
    for a in range(n):
        for d in range(m):
            near[a, d] = d
    return near


def _nearest_columns(cost: np.ndarray, k: int) -> np.ndarray:
    """Per row of ``cost``, the columns of its ``k`` smallest entries, smallest first
    (ties in column order), as C-contiguous int64."""
    near = np.argpartition(cost, k - 1, axis=1)[:, :k]
    order = np.take_along_axis(cost, near, axis=1).argsort(axis=1, kind="stable")
    return np.ascontiguousarray(np.take_along_axis(near, order, axis=1), dtype=np.int64)


def station_neighbours(time_s: np.ndarray, m: int, k: int) -> np.ndarray:
    """The ``k`` nearest stations of each task, by mean flight time both ways.

    Parameters
    ----------
    time_s
        ``(m+n, m+n)`` leg times; stations first.
    m
        Number of stations.
    k
        Stations per task (all of them when ``k >= m``).

    Returns
    -------
    numpy.ndarray
        ``(n, min(k, m))`` int64 station indices, nearest first: where Or-opt may put a
        segment first in a route (or open an idle drone).
    """
    t = np.asarray(time_s, dtype=np.float64)
    sym = t[m:, :m] + t[:m, m:].T
    k = max(1, min(int(k), m))
    if k == m:
        return np.ascontiguousarray(np.broadcast_to(np.arange(m), sym.shape), dtype=np.int64)
    return _nearest_columns(sym, k)


def granular_neighbours(time_s: np.ndarray, m: int, k: int) -> np.ndarray:
    """The ``k`` nearest other tasks of each task, by mean flight time both ways.

    Parameters
    ----------
    time_s
        ``(m+n, m+n)`` leg times; stations first.
    m
        Number of stations.
    k
        Neighbours per task (all other tasks when ``k >= n - 1``).

    Returns
    -------
    numpy.ndarray
        ``(n, min(k, n-1))`` int64 terminal indices (``m + task``), nearest first; the
        local search's granular neighbourhoods.
    """
    t = np.asarray(time_s, dtype=np.float64)[m:, m:]
    n = t.shape[0]
    if n == 1:
        return np.full((1, 1), -1, dtype=np.int64)
    sym = t + t.T
    np.fill_diagonal(sym, np.inf)
    k = max(1, min(int(k), n - 1))
    return _nearest_columns(sym, k) + m
