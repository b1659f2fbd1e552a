"""A memory-friendly numbering of the tasks for the GA at city scale.

The decoder and the local search read the ``(m+n, m+n)`` time and distance matrices at
random places; at 1,000 tasks they are about 10 MB each and no longer fit in the cache.
Numbering the tasks along a nearest-neighbour chain puts a task's granular neighbours
near it in the matrices' rows and columns, so that a pass of the local search reads far
less memory. The GA works in this numbering and maps its plans back
(:class:`~.deap_ga` ``DecoderData``); up to :data:`LOCALITY_TASKS` tasks the numbering is
the identity.
"""

from __future__ import annotations

import numpy as np

#: Above this many tasks the GA renumbers them (below, the matrices fit in the cache).
LOCALITY_TASKS = 200


def locality_order(time_s: np.ndarray, m: int) -> np.ndarray:
    """Tasks (0-based) along a greedy nearest-neighbour chain by mean time both ways.

    Parameters
    ----------
    time_s
        ``(m+n, m+n)`` leg times; stations first.
    m
        Number of stations.

    Returns
    -------
    numpy.ndarray
        A permutation of ``0..n-1`` (int64): the identity up to :data:`LOCALITY_TASKS`
        tasks, else the chain from the task nearest to station 0. O(n^2) numpy work.
    """
    t = np.asarray(time_s, dtype=np.float64)
    n = t.shape[0] - m
    if n <= LOCALITY_TASKS:
        return np.arange(n, dtype=np.int64)
    sym = t[m:, m:] + t[m:, m:].T
    free = np.ones(n, dtype=bool)
    order = np.empty(n, dtype=np.int64)
    cur = int(np.argmin(t[0, m:]))
    for k in range(n):
        order[k] = cur
        free[cur] = False
        if k + 1 < n:
            row = np.where(free, sym[cur], np.inf)
            cur = int(np.argmin(row))
    return order
