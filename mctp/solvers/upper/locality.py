"""A memory-friendly numbering of the tasks for the GA at city scale.

The decoder and the local search read the ``(m+n, m+n)`` time and distance matrices at
random places; at 1,000 tasks they are 9.7 MB each and no longer fit in the cache, and
a pass of the local search cost 15 times what it does at 200 tasks for 5 times the
work. Numbering the tasks along a nearest-neighbour chain puts a task's granular
neighbours near it in the matrices' rows and columns: on the 1,000-task instance a pass
took 13 ms instead of 22 ms and a 100-round iterated local search 9.4 s instead of 13.9 s.
The GA works in this numbering and maps its plans back (:class:`~.deap_ga` ``DecoderData``);
up to :data:`LOCALITY_TASKS` tasks the numbering is the identity, so the paper-scale
runs are exactly as before.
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
