"""Holds for a fixed choice of sides: the least holds that keep every disjunction on a
given side, and the repair of holds that break some disjunctions.

With each disjunction's side fixed, every constraint of
:class:`~mctp.models.lower.HoldingProblem` is a difference of two drones' *delays* (a
drone's delay at an event is the sum of its holds up to it): ``d_x - d_y <= c``, and so
are the holds' own bounds (``0 <= d_i - d_(i-1) <= cap``). Such a system has a least
solution when it has any (the longest paths from the time origin, Bellman-Ford), and that
solution is smallest in every delay, so it minimises the total hold among all holds with
those sides. :func:`least_holds` computes it from feasible holds (and repeats with the sides
the new holds satisfy until nothing improves); :func:`repair_holds` turns holds that break
some disjunctions (a relaxation's optimum, in row generation) into feasible ones: the sides
the holds satisfy are kept and each broken disjunction gets the side whose least solution
costs less. Both are heuristics for an incumbent
(:mod:`mctp.solvers.lower.by_parts`); grid mode keeps whole steps (every bound is then a
whole number of steps).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mctp.models.lower import HoldingProblem, check_holds


@dataclass(frozen=True)
class _Graph:
    """The difference constraints of ``problem`` with sides left open: nodes are the holds
    (a drone's delay up to and including that hold) and the origin ``n``."""

    node: np.ndarray  # per event: its delay node (the origin for an event with no hold)
    prev: np.ndarray  # per hold: the node before it on its drone (the origin for the first)
    src: np.ndarray  # fixed rows d[dst] >= d[src] + w
    dst: np.ndarray
    w: np.ndarray


def _graph(problem: HoldingProblem) -> _Graph | None:
    """The fixed rows (holds within ``[0, cap]``, sortie rows) as a graph; ``None`` when some
    event's run of holds does not start at its drone's first hold (then an event is not
    one drone's delay)."""
    n = problem.n_holds
    owner = problem.hold_owner[:, 0]
    starts = np.r_[True, owner[1:] != owner[:-1]]
    drone_first = np.maximum.accumulate(np.where(starts, np.arange(n), 0))
    first, last = problem.event_first, problem.event_last
    has = last > first
    if (drone_first[first[has]] != first[has]).any() or (
            owner[first[has]] != owner[last[has] - 1]).any():
        return None
    node = np.where(has, last - 1, n)
    prev = np.where(starts, n, np.arange(n) - 1)
    const = problem.event_const
    x, y = (problem.linear.T if len(problem.linear) else (np.zeros(0, np.int64),) * 2)
    # E[x] - E[y] <= c  <=>  d_y >= d_x - (c - const_x + const_y)
    src = np.r_[prev, np.arange(n), node[x]]
    dst = np.r_[np.arange(n), prev, node[y]]
    w = np.r_[np.zeros(n), np.full(n, -problem.hold_cap_s),
              -(problem.linear_bounds - const[x] + const[y])]
    return _Graph(node, prev, src, dst, w)


def _side_rows(problem: HoldingProblem, graph: _Graph, rows: np.ndarray, side: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Disjunctions ``rows`` held on ``side`` (0: first, 1: second) as graph rows."""
    d = problem.disjunctions[rows]
    c = problem.bounds[rows]
    xs = np.where(side == 0, d[:, 0], d[:, 2])
    ys = np.where(side == 0, d[:, 1], d[:, 3])
    cs = np.where(side == 0, c[:, 0], c[:, 1])
    const = problem.event_const
    return graph.node[xs], graph.node[ys], -(cs - const[xs] + const[ys])


def _least(problem: HoldingProblem, graph: _Graph, extra) -> np.ndarray | None:
    """The least holds meeting the fixed rows and ``extra`` graph rows; ``None`` if none."""
    n = problem.n_holds
    src = np.r_[graph.src, extra[0]]
    dst = np.r_[graph.dst, extra[1]]
    w = np.r_[graph.w, extra[2]]
    delay = np.zeros(n + 1)
    for _ in range(n + 2):
        new = delay.copy()
        np.maximum.at(new, dst, delay[src] + w)
        if new[n] > 1e-9:
            return None  # the origin pushed: a positive cycle
        if np.array_equal(new, delay):
            break
        delay = new
    else:
        return None
    before = np.where(graph.prev == n, 0.0, delay[np.minimum(graph.prev, n)])
    holds = np.maximum(delay[:n] - before, 0.0)
    if problem.mode == "grid":
        holds = np.rint(holds / problem.dt_s) * problem.dt_s
    return holds


def _sides_at(problem: HoldingProblem, holds: np.ndarray, tol: float = 1e-9
              ) -> tuple[np.ndarray, np.ndarray]:
    """Per disjunction, whether its first and its second side hold at ``holds``."""
    e = problem.events(holds)
    d, c = problem.disjunctions, problem.bounds
    return (e[d[:, 0]] - e[d[:, 1]] <= c[:, 0] + tol,
            e[d[:, 2]] - e[d[:, 3]] <= c[:, 1] + tol)


def least_holds(problem: HoldingProblem, holds: np.ndarray, rounds: int = 5) -> np.ndarray:
    """The least holds that keep every disjunction on a side that ``holds`` satisfy.

    ``holds`` must be feasible (:func:`~mctp.models.lower.check_holds`); the answer is
    feasible and no larger in any delay, hence in the total. ``holds`` come back unchanged
    when the problem's events are not per-drone delays.
    """
    holds = np.asarray(holds, dtype=float)
    graph = None if problem.n_holds == 0 else _graph(problem)
    if graph is None:
        return holds
    rows = np.arange(problem.n_disjunctions)
    best = holds
    for _ in range(rounds):
        first_ok, _ = _sides_at(problem, best)
        out = _least(problem, graph, _side_rows(problem, graph, rows,
                                                np.where(first_ok, 0, 1)))
        if out is None or not check_holds(problem, out, tol=1e-6)[0] or \
                problem.objective(out) >= problem.objective(best) - 1e-9:
            break
        best = out
    return best


def repair_holds(problem: HoldingProblem, holds: np.ndarray, keep: np.ndarray | None = None,
                 max_steps: int | None = None, deadline: float | None = None
                 ) -> np.ndarray | None:
    """Feasible holds built from ``holds`` (which may break disjunctions), or ``None``.

    The disjunctions ``keep`` (a boolean mask; default all) that ``holds`` satisfy keep a
    side they satisfy; then, from the least holds of those sides, the disjunction broken
    first in time gets the side whose least solution (with every side chosen so far) has
    the smaller total hold, and so on until no disjunction is broken; the result is
    polished by :func:`least_holds`. ``None`` when some broken disjunction has no side
    left that the chosen ones allow, after ``max_steps`` choices (default: the number of
    disjunctions) or past ``deadline`` (a ``time.perf_counter()`` value).
    """
    holds = np.asarray(holds, dtype=float)
    graph = None if problem.n_holds == 0 else _graph(problem)
    if graph is None:
        return None
    first_ok, second_ok = _sides_at(problem, holds)
    mask = first_ok | second_ok
    if keep is not None:
        mask &= keep
    rows = list(np.flatnonzero(mask).tolist())
    sides = list(np.where(first_ok, 0, 1)[mask].tolist())
    d = problem.disjunctions
    e_const = problem.event_const

    def least(extra_row=None, extra_side=None):
        r = np.array(rows + ([] if extra_row is None else [extra_row]), dtype=np.int64)
        s = np.array(sides + ([] if extra_side is None else [extra_side]), dtype=np.int64)
        return _least(problem, graph, _side_rows(problem, graph, r, s))

    current = least()
    if current is None:
        return None
    for _ in range(problem.n_disjunctions if max_steps is None else max_steps):
        f1, f2 = _sides_at(problem, current)
        broken = np.flatnonzero(~(f1 | f2))
        if not len(broken):
            break
        if deadline is not None and time.perf_counter() > deadline:
            return None
        e = problem.events(current)
        when = np.minimum(e[d[broken, 1]], e[d[broken, 3]]) - e_const[0]
        k = int(broken[np.argmin(when)])
        options = [least(k, s) for s in (0, 1)]
        costs = [np.inf if o is None else problem.objective(o) for o in options]
        if not np.isfinite(min(costs)):
            return None
        side = int(np.argmin(costs))
        rows.append(k)
        sides.append(side)
        current = options[side]
    else:
        return None
    if not check_holds(problem, current, tol=1e-6)[0]:
        return None
    return least_holds(problem, current)
