"""The lower level: holding-time assignment (paper eqs. 6-8), as immutable data.

Given the upper level's routes, drone ``u``'s timeline is fixed up to a hold ``h >= 0``
at each node it leaves (its start station included). Every time on it is an *event*:
a constant plus the sum of a contiguous run of holds (eq. 7's recursion), so a
conflict between two drones is a disjunction of two difference constraints,

    E[x1] - E[y1] <= c1   or   E[x2] - E[y2] <= c2,

which covers every kind:

* leg against leg (offset ``d = D_b - D_a`` outside each forbidden interval
  ``[lo, hi]``): ``D_b - D_a <= lo - eps`` or ``D_a - D_b <= -(hi + eps)``;
* leg against a hover ``[A, D']`` (the leg near the hover point during ``[u, v]`` after
  its departure ``D``): ``D - A <= -v - eps`` or ``D' - D <= u - eps``;
* hover against hover at points closer than the separation, and two drones on one
  station: the two stays do not overlap, ``D1 - A2 <= -eps`` or ``D2 - A1 <= -eps``.

Event 0 is the time origin (always 0). Holds are indexed globally; ``hold_owner`` names
the drone and node of each. The objective is the total hold (f4); ``hold_cap_s`` bounds
any single hold. Backends in :mod:`mctp.solvers.lower` solve it; :func:`check_holds`
is its single evaluator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mctp.frozen_arrays import read_only

#: Strictness of every disjunction: a forbidden interval is closed, so the offset must
#: stay this far outside it.
EPS_S = 1e-3


@dataclass(frozen=True)
class HoldingProblem:
    """Immutable data of the holding-time assignment.

    Parameters
    ----------
    hold_owner
        ``(H, 2)``: route index and stop position of each hold, as
        :func:`mctp.models.upper.evaluate` and :func:`mctp.models.schedule.build_schedule`
        key them (position -1 is before take-off, ``p`` is after the drone's ``p``-th leg).
    event_const, event_first, event_last
        Event ``e`` is ``event_const[e] + sum(h[event_first[e]:event_last[e]])``.
    disjunctions
        ``(K, 4)`` int: ``x1, y1, x2, y2`` event indices; with ``bounds`` ``(K, 2)``:
        ``c1, c2``. Each row asks ``E[x1] - E[y1] <= c1`` or ``E[x2] - E[y2] <= c2``.
    kinds
        Per disjunction, what it keeps apart (``leg-leg``, ``leg-hover``, ...), and
        ``labels`` naming the two movements.
    hold_cap_s
        Upper bound of any single hold (``inf``: none).
    horizon_s
        A bound on every event time used for big-M constants.
    mode, dt_s
        ``exact`` or ``grid``; in ``grid`` mode holds are whole multiples of ``dt_s``.
    """

    uav_ids: tuple[str, ...]
    hold_owner: np.ndarray
    event_const: np.ndarray
    event_first: np.ndarray
    event_last: np.ndarray
    disjunctions: np.ndarray
    bounds: np.ndarray
    kinds: tuple[str, ...]
    labels: tuple[str, ...]
    hold_cap_s: float = float("inf")
    horizon_s: float = 0.0
    mode: str = "exact"
    dt_s: float = 10.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "hold_owner", read_only(self.hold_owner, np.int64).reshape(-1, 2))
        for name in ("event_const",):
            object.__setattr__(self, name, read_only(getattr(self, name)))
        for name in ("event_first", "event_last"):
            object.__setattr__(self, name, read_only(getattr(self, name), np.int64))
        object.__setattr__(self, "disjunctions",
                           read_only(self.disjunctions, np.int64).reshape(-1, 4))
        object.__setattr__(self, "bounds", read_only(self.bounds).reshape(-1, 2))
        if self.mode not in ("exact", "grid"):
            raise ValueError(f"mode must be exact or grid, got {self.mode}")

    @property
    def n_holds(self) -> int:
        """Number of hold variables."""
        return len(self.hold_owner)

    @property
    def n_disjunctions(self) -> int:
        """Number of conflict disjunctions."""
        return len(self.disjunctions)

    def event_matrix(self):
        """Sparse ``(events, holds)`` 0/1 matrix ``S`` with ``E = const + S h``."""
        import scipy.sparse as sp

        rows, cols = [], []
        for e, (a, b) in enumerate(zip(self.event_first, self.event_last, strict=True)):
            rows.extend([e] * (b - a))
            cols.extend(range(a, b))
        return sp.csr_matrix((np.ones(len(rows)), (rows, cols)),
                             shape=(len(self.event_const), self.n_holds))

    def events(self, holds: np.ndarray) -> np.ndarray:
        """Every event time for the given holds."""
        csum = np.r_[0.0, np.cumsum(np.asarray(holds, dtype=float))]
        return self.event_const + csum[self.event_last] - csum[self.event_first]

    def big_m(self) -> float:
        """A constant larger than any difference of event times that matters."""
        cap = self.hold_cap_s if np.isfinite(self.hold_cap_s) else self.horizon_s
        return 2.0 * (self.horizon_s + cap * max(1, self.n_holds)) + 1.0


def check_holds(problem: HoldingProblem, holds: np.ndarray, tol: float = 1e-6
                ) -> tuple[bool, list[int]]:
    """Whether ``holds`` satisfy every disjunction; the indices of those broken."""
    holds = np.asarray(holds, dtype=float)
    if holds.shape != (problem.n_holds,) or (holds < -tol).any() or (
            holds > problem.hold_cap_s + tol).any():
        return False, list(range(problem.n_disjunctions))
    e = problem.events(holds)
    x1, y1, x2, y2 = problem.disjunctions.T
    c1, c2 = problem.bounds.T
    ok = (e[x1] - e[y1] <= c1 + tol) | (e[x2] - e[y2] <= c2 + tol)
    return bool(ok.all()), np.flatnonzero(~ok).tolist()


@dataclass(frozen=True)
class Stay:
    """A drone at a node: from arrival event ``arrive`` to departure event ``depart``."""

    uav: int
    node: int
    arrive: int
    depart: int | None
    kind: str


def build_holding_problem(problem, plan, cache, terminal_xyz: np.ndarray, rules,
                          hold_cap_s: float | None = None) -> HoldingProblem:
    """The holding-time assignment of an upper-level plan (exact mode).

    Parameters
    ----------
    problem, plan
        The upper level (:class:`mctp.models.upper.AllocationProblem`) and its plan.
    cache
        A :class:`mctp.geometry.conflicts.ForbiddenOffsetCache` over leg keys
        ``(k, j)`` (terminal indices).
    terminal_xyz
        ``(m + n, 3)`` terminal positions.
    rules
        The scenario's :class:`mctp.scenario.ConflictRules`.
    hold_cap_s
        Bound on any single hold; default twice the longest drone timeline.
    """
    from mctp.geometry.conflicts import hovers_conflict

    m = problem.n_stations
    ids = problem.station_ids + problem.task_ids
    const: list[float] = [0.0]
    first: list[int] = [0]
    last: list[int] = [0]
    owner: list[tuple[int, int]] = []
    legs: list[tuple[int, int, tuple[int, int]]] = []  # (uav, depart event, leg key)
    stays: list[Stay] = []

    def event(c: float, a: int, b: int) -> int:
        const.append(c)
        first.append(a)
        last.append(b)
        return len(const) - 1

    for r, route in enumerate(plan.routes):
        nodes = [route.start, *route.stops, route.end]
        g0 = len(owner)
        t = 0.0
        arrive = 0  # the origin: parked at the start from time 0
        for p, (a, b) in enumerate(zip(nodes[:-1], nodes[1:], strict=True)):
            owner.append((r, p - 1))  # the hold at node p: -1 before take-off
            dep = event(t, g0, g0 + p + 1)
            kind = "start" if p == 0 else ("task" if a >= m else "recharge")
            stays.append(Stay(r, a, arrive, dep, kind))
            key = (a, b)
            legs.append((r, dep, key))
            t += cache.leg(key).duration_s
            arrive = event(t, g0, g0 + p + 1)
            if p < len(nodes) - 2:
                t += float(problem.work_s[b - m]) if b >= m else float(problem.swap_s)
        stays.append(Stay(r, nodes[-1], arrive, None, "end"))
    horizon = max(const)
    cap = 2.0 * horizon if hold_cap_s is None else float(hold_cap_s)
    rows: list[tuple[int, int, int, int]] = []
    bounds: list[tuple[float, float]] = []
    kinds: list[str] = []
    labels: list[str] = []

    def add(row, bound, kind, label):
        rows.append(row)
        bounds.append(bound)
        kinds.append(kind)
        labels.append(label)

    def name(key):
        return f"{ids[key[0]]}->{ids[key[1]]}"

    # leg against leg
    pairs = [(i, j) for i in range(len(legs)) for j in range(i + 1, len(legs))
             if legs[i][0] != legs[j][0]]
    sets = cache.offsets_many([(legs[i][2], legs[j][2]) for i, j in pairs], rules)
    for (i, j), intervals in zip(pairs, sets, strict=True):
        (ua, da, ka), (ub, db, kb) = legs[i], legs[j]
        for lo, hi in intervals:
            add((db, da, da, db), (lo - EPS_S, -(hi + EPS_S)), "leg-leg",
                f"u{ua}:{name(ka)} / u{ub}:{name(kb)}")
    # leg against a hover at a task
    hovers = [s for s in stays if s.kind == "task"]
    for r, dep, key in legs:
        for s in hovers:
            if s.uav == r:
                continue
            for u, v in cache.hover_window(key, terminal_xyz[s.node], rules):
                add((dep, s.arrive, s.depart, dep), (-v - EPS_S, u - EPS_S), "leg-hover",
                    f"u{r}:{name(key)} / u{s.uav}:{ids[s.node]}")
    # hover against hover (rule a), and one drone per station at a time
    for i, a in enumerate(stays):
        for b in stays[i + 1:]:
            if a.uav == b.uav:
                continue
            if a.kind == "task" and b.kind == "task":
                if not hovers_conflict(terminal_xyz[a.node], terminal_xyz[b.node], rules):
                    continue
                kind = "hover-hover"
            elif a.kind != "task" and b.kind != "task" and a.node == b.node:
                kind = "station"
            else:
                continue
            label = f"u{a.uav}:{ids[a.node]} / u{b.uav}:{ids[b.node]}"
            if a.depart is None and b.depart is None:
                raise ValueError(f"two drones end at station '{ids[a.node]}'")
            if a.depart is None or b.kind == "start":
                a, b = b, a  # now b ends there or a is the parked start: a must leave first
            if a.kind == "start" or b.depart is None:
                row = (a.depart, b.arrive, a.depart, b.arrive)
                add(row, (-EPS_S, -EPS_S), kind, label)
            else:
                add((a.depart, b.arrive, b.depart, a.arrive), (-EPS_S, -EPS_S), kind, label)
    return HoldingProblem(
        uav_ids=tuple(f"u{route.start + 1}" for route in plan.routes),
        hold_owner=np.array(owner, dtype=np.int64).reshape(-1, 2),
        event_const=np.array(const), event_first=np.array(first), event_last=np.array(last),
        disjunctions=np.array(rows, dtype=np.int64).reshape(-1, 4),
        bounds=np.array(bounds).reshape(-1, 2), kinds=tuple(kinds), labels=tuple(labels),
        hold_cap_s=cap, horizon_s=horizon)
