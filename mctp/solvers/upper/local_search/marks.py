"""Don't-look marks: skip the anchors whose neighbourhood has not changed.

``marks`` (int64): ``marks[0]`` the move clock, ``marks[1]`` the clock of the last change
that concerns every anchor (the number of drones flying changed), ``marks[2 + r]`` the
clock of route r's last change, ``marks[2 + m + op * T + x]`` the clock at which operator
``op`` (:data:`TWO_OPT`, :data:`OR_OPT`, :data:`SWAP`, :data:`TWO_OPT_STAR`) last found no
move for anchor terminal x (T terminals). An anchor whose candidate routes are all
unchanged since then, none of them the longest route, is skipped (route-level don't-look
bits, as in HGS; a move's gain depends on other routes only through the makespan, so
moves touching the longest route are always priced). An empty array disables the marks.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: The operators' rows of the marks.
TWO_OPT, OR_OPT, SWAP, TWO_OPT_STAR = 0, 1, 2, 3


@njit(cache=True)
def new_marks(m, terminals):
    """Marks with every anchor untested."""
    marks = np.zeros(2 + m + 4 * terminals, dtype=np.int64)
    marks[2 + m:] = -1
    return marks


@njit(cache=True)
def no_marks():
    """The empty marks: every anchor is always tested."""
    return np.empty(0, dtype=np.int64)


@njit(cache=True, inline="always")
def stamp(marks, r):
    """Route ``r`` changed now."""
    if marks.shape[0] > 0:
        marks[0] += 1
        marks[2 + r] = marks[0]


@njit(cache=True)
def stamp_all(marks):
    """A change that concerns every anchor (the fleet size changed)."""
    if marks.shape[0] > 0:
        marks[0] += 1
        marks[1] = marks[0]


@njit(cache=True, inline="always")
def unchanged(marks, m, op, x, r):
    """Whether route ``r`` is unchanged since operator ``op`` last tested anchor ``x``."""
    if marks.shape[0] == 0:
        return False
    t = marks[2 + m + op * ((marks.shape[0] - 2 - m) // 4) + x]
    return t >= marks[2 + r] and t >= marks[1]


@njit(cache=True, inline="always")
def tested(marks, m, op, x):
    """Operator ``op`` found no move for anchor ``x`` now."""
    if marks.shape[0] > 0:
        marks[2 + m + op * ((marks.shape[0] - 2 - m) // 4) + x] = marks[0]
