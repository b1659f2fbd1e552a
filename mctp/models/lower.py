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

Under a temporal buffer ``B`` (``ConflictRules.time_buffer_s``) every forbidden interval
and window comes widened by ``B`` on both sides (from the forbidden-offset cache) and two
stays keep ``B`` apart (``-eps - B``), so the plan survives any relative shift of two
drones' timelines within ``[-B, B]``.

Each sortie stays within the endurance, holds included: a linear row
``E[landing] - E[take-off] <= endurance``. In ``grid`` mode (the paper's 10 s state-time
graph) the same rows hold with ``eps = dt`` and every event and hold in whole steps.

Event 0 is the time origin (always 0). Holds are indexed globally; ``hold_owner`` names
the drone and node of each. The objective is the total hold (f4); ``hold_cap_s`` bounds
any single hold. Backends in :mod:`mctp.solvers.lower` solve it; :func:`check_holds`
is its single evaluator (:func:`rows_hold` says which rows hold). Drones that no conflict
ties together are independent, so every backend's answer comes by parts
(:mod:`mctp.solvers.lower.by_parts`: the exact ones by row generation from the conflicts
that zero holds leave).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from mctp.errors import OutOfTimeError
from mctp.support.frozen_arrays import read_only

#: Leg pairs whose forbidden sets one step of a build with a deadline computes (a
#: fraction of a second of work on a busy city's legs, so the deadline is looked at often).
PAIRS_PER_STEP = 500
#: Strictness of every disjunction: a forbidden interval is closed, so the offset must
#: stay this far outside it.
EPS_S = 1e-3
#: Movements whose times at zero holds come closer than this (s, plus the temporal
#: buffer) are concurrent (:func:`build_holding_problem`'s ``concurrent_only``): far
#: above :data:`EPS_S` and the rounding of event times, so no row that zero holds
#: could break is left out.
CONCURRENT_REACH_S = 1.0


@dataclass(frozen=True)
class HoldingProblem:
    """Immutable data of the holding-time assignment.

    Parameters
    ----------
    hold_owner
        ``(H, 2)``: route index and stop position of each hold, as
        :func:`mctp.models.upper.evaluate` and :func:`mctp.plans.schedule.build_schedule`
        key them (position -1 is before take-off, ``p`` is after the drone's ``p``-th leg).
    event_const, event_first, event_last
        Event ``e`` is ``event_const[e] + sum(h[event_first[e]:event_last[e]])``.
    disjunctions
        ``(K, 4)`` int: ``x1, y1, x2, y2`` event indices; with ``bounds`` ``(K, 2)``:
        ``c1, c2``. Each row asks ``E[x1] - E[y1] <= c1`` or ``E[x2] - E[y2] <= c2``.
    kinds
        Per disjunction, what it keeps apart (``leg-leg``, ``leg-hover``, ...), and
        ``labels`` naming the two movements.
    linear, linear_bounds
        ``(L, 2)`` event pairs ``x, y`` and ``(L,)`` bounds ``c``: every row asks
        ``E[x] - E[y] <= c`` (each sortie within the endurance, holds included).
    end_events
        Per drone, the event of its arrival at its end station (for the makespan).
    hold_offset_s
        ``(H,)`` time the drone also spends at each hold's node beyond the decision ``h``
        (in grid mode, the rounding of flight and work times up to whole steps); the
        schedule's hold is ``h + hold_offset_s``.
    hold_cap_s
        Upper bound of any single hold (``inf``: none).
    horizon_s
        A bound on every event time used for big-M constants.
    mode, dt_s
        ``exact`` or ``grid``; in ``grid`` mode every event is a whole multiple of
        ``dt_s`` and so is every hold.
    makespan_weight
        Weight of the makespan (the latest end-station arrival) added to the total hold
        in the objective; 0 (default) minimises the total hold alone, a small value
        breaks ties towards the earliest finish.
    concurrent_only
        Whether only the rows of movements concurrent at zero holds are here
        (:func:`build_holding_problem`'s ``concurrent_only``): a part of the plan's
        problem that zero holds break exactly where the whole one breaks.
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
    linear: np.ndarray = field(default_factory=lambda: np.zeros((0, 2), dtype=np.int64))
    linear_bounds: np.ndarray = field(default_factory=lambda: np.zeros(0))
    end_events: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    hold_offset_s: np.ndarray | None = None
    makespan_weight: float = 0.0
    concurrent_only: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "hold_owner", read_only(self.hold_owner, np.int64).reshape(-1, 2))
        for name in ("event_const",):
            object.__setattr__(self, name, read_only(getattr(self, name)))
        for name in ("event_first", "event_last", "end_events"):
            object.__setattr__(self, name, read_only(getattr(self, name), np.int64))
        object.__setattr__(self, "disjunctions",
                           read_only(self.disjunctions, np.int64).reshape(-1, 4))
        object.__setattr__(self, "bounds", read_only(self.bounds).reshape(-1, 2))
        object.__setattr__(self, "linear", read_only(self.linear, np.int64).reshape(-1, 2))
        object.__setattr__(self, "linear_bounds", read_only(self.linear_bounds).reshape(-1))
        offset = np.zeros(len(self.hold_owner)) if self.hold_offset_s is None else \
            self.hold_offset_s
        object.__setattr__(self, "hold_offset_s", read_only(offset).reshape(-1))
        if self.mode not in ("exact", "grid"):
            raise ValueError(f"mode must be exact or grid, got {self.mode}")
        if self.mode == "grid" and not self.dt_s > 0:
            raise ValueError(f"dt_s must be > 0 in grid mode, got {self.dt_s}")

    @property
    def n_holds(self) -> int:
        """Number of hold variables."""
        return len(self.hold_owner)

    @property
    def n_disjunctions(self) -> int:
        """Number of conflict disjunctions."""
        return len(self.disjunctions)

    @property
    def n_uavs(self) -> int:
        """Number of drones (routes)."""
        return len(self.uav_ids)

    @property
    def step_s(self) -> float:
        """The hold quantum: ``dt_s`` in grid mode, 0 (continuous) in exact mode."""
        return self.dt_s if self.mode == "grid" else 0.0

    def events(self, holds: np.ndarray) -> np.ndarray:
        """Every event time for the given holds."""
        csum = np.r_[0.0, np.cumsum(np.asarray(holds, dtype=float))]
        return self.event_const + csum[self.event_last] - csum[self.event_first]

    def objective(self, holds: np.ndarray) -> float:
        """Total hold plus ``makespan_weight`` times the latest end arrival."""
        holds = np.asarray(holds, dtype=float)
        value = float(holds.sum())
        if self.makespan_weight and len(self.end_events):
            value += self.makespan_weight * float(self.events(holds)[self.end_events].max())
        return value

    def plan_holds(self, holds) -> dict[tuple[int, int], float]:
        """The schedule's holds ``{(route, position): seconds}`` (offsets included)."""
        total = np.asarray(holds, dtype=float) + self.hold_offset_s
        return {(int(r), int(p)): float(v) for (r, p), v in zip(self.hold_owner, total,
                                                               strict=True) if v > 1e-9}

    def big_m(self) -> float:
        """A constant larger than any difference of event times that matters."""
        cap = self.hold_cap_s if np.isfinite(self.hold_cap_s) else self.horizon_s
        return 2.0 * (self.horizon_s + cap * max(1, self.n_holds)) + 1.0


def check_holds(problem: HoldingProblem, holds: np.ndarray, tol: float = 1e-6
                ) -> tuple[bool, list[int]]:
    """Whether ``holds`` satisfy every constraint; the indices of the disjunctions broken.

    The constraints: holds within ``[0, hold_cap_s]`` (whole steps in grid mode), every
    disjunction, every linear row (sortie endurance). A broken linear row or a hold out
    of range makes the answer ``False`` even when no disjunction is broken.
    """
    holds = np.asarray(holds, dtype=float)
    if holds.shape != (problem.n_holds,) or (holds < -tol).any() or (
            holds > problem.hold_cap_s + tol).any():
        return False, list(range(problem.n_disjunctions))
    e = problem.events(holds)
    x1, y1, x2, y2 = problem.disjunctions.T
    c1, c2 = problem.bounds.T
    ok = (e[x1] - e[y1] <= c1 + tol) | (e[x2] - e[y2] <= c2 + tol)
    x, y = problem.linear.T
    linear_ok = bool((e[x] - e[y] <= problem.linear_bounds + tol).all())
    if problem.mode == "grid":
        steps = holds / problem.dt_s
        linear_ok &= bool((np.abs(steps - np.rint(steps)) <= tol).all())
    broken = np.flatnonzero(~ok).tolist()
    return bool(ok.all()) and linear_ok, broken


def rows_hold(problem: HoldingProblem, holds: np.ndarray, tol: float = 0.0
               ) -> tuple[np.ndarray, np.ndarray]:
    """Whether each disjunction and each linear row holds for ``holds`` (within ``tol``)."""
    e = problem.events(holds)
    d, c = problem.disjunctions, problem.bounds
    ok_d = ((e[d[:, 0]] - e[d[:, 1]] <= c[:, 0] + tol)
            | (e[d[:, 2]] - e[d[:, 3]] <= c[:, 1] + tol)) if len(d) else np.zeros(0, bool)
    lin = problem.linear
    ok_l = (e[lin[:, 0]] - e[lin[:, 1]] <= problem.linear_bounds + tol) if len(lin) else \
        np.zeros(0, dtype=bool)
    return ok_d, ok_l


@dataclass(frozen=True)
class Stay:
    """A drone at a node: from arrival event ``arrive`` to departure event ``depart``."""

    uav: int
    node: int
    arrive: int
    depart: int | None
    kind: str


def _runs(steps: np.ndarray) -> list[tuple[int, int]]:
    """Maximal runs ``(first, last)`` of consecutive integers in sorted ``steps``."""
    if len(steps) == 0:
        return []
    breaks = np.flatnonzero(np.diff(steps) != 1)
    firsts = np.r_[steps[0], steps[breaks + 1]]
    lasts = np.r_[steps[breaks], steps[-1]]
    return list(zip(firsts.tolist(), lasts.tolist(), strict=True))


def _close_leg_pairs(legs: list, cache, rules, concurrent: np.ndarray | None = None
                     ) -> list[tuple[int, int]]:
    """Pairs ``i < j`` of legs of different drones whose boxes come within the separation.

    The same test as the exact forbidden sets' own first step
    (:func:`~mctp.geometry.conflicts.exact.box_margin_m` per axis), so the pairs left
    out have empty forbidden sets; in row-major order. ``concurrent``: a ``(n, n)`` bool
    mask that the pairs must also be in (see :func:`build_holding_problem`).
    """
    from mctp.geometry.conflicts.exact import box_margin_m

    if len(legs) < 2:
        return []
    uav = np.array([leg.uav for leg in legs], dtype=np.int64)
    close = uav[:, None] != uav[None, :]
    if concurrent is not None:
        close &= concurrent
    rows = np.flatnonzero(close.any(axis=1))  # only these legs' boxes are needed
    if len(rows) == 0:
        return []
    boxes = [cache.leg_box(legs[k].key) for k in rows]
    lo = np.zeros((len(legs), 3))
    hi = np.zeros((len(legs), 3))
    lo[rows] = [box[0] for box in boxes]
    hi[rows] = [box[1] for box in boxes]
    margin = box_margin_m(rules) + 1e-6  # a little wider than the exact test: rounding
    for axis in range(3):
        close &= (lo[:, None, axis] <= hi[None, :, axis] + margin[axis]) & (
            lo[None, :, axis] <= hi[:, None, axis] + margin[axis])
    i, j = np.nonzero(np.triu(close, 1))
    return list(zip(i.tolist(), j.tolist(), strict=True))


def _stay_pairs(stays: list[Stay], terminal_xyz: np.ndarray, rules) -> list[tuple[int, int]]:
    """Pairs ``i < j`` of stays of different drones that must not overlap in time, sorted:
    two hovers at task points within the separation
    (:func:`~mctp.geometry.conflicts.exact.points_conflict_matrix`'s test), or two stays
    on one station.

    The hovers' candidate pairs come from a k-d tree at the 3D reach of the separation's
    box (a superset), so only they are tested.
    """
    from scipy.spatial import cKDTree

    from mctp.domain.types import within
    from mctp.geometry.conflicts.exact import box_margin_m, check_rules

    check_rules(rules)
    uav = np.array([s.uav for s in stays], dtype=np.int64)
    task = np.flatnonzero([s.kind == "task" for s in stays])
    found: list[tuple[int, int]] = []
    if len(task) > 1:
        pts = terminal_xyz[np.array([stays[i].node for i in task])].astype(float)
        # a pair within the separation is within each axis' margin, so this close in 3D
        reach = float(np.sqrt((box_margin_m(rules) ** 2).sum())) * (1.0 + 1e-9) + 1e-9
        a, b = cKDTree(pts).query_pairs(reach, output_type="ndarray").T.reshape(2, -1)
        keep = within(pts[a] - pts[b], rules) & (uav[task[a]] != uav[task[b]])
        i, j = task[a[keep]], task[b[keep]]
        found = list(zip(np.minimum(i, j).tolist(), np.maximum(i, j).tolist(), strict=True))
    at_station: dict[int, list[int]] = {}
    for i, stay in enumerate(stays):
        if stay.kind != "task":
            at_station.setdefault(stay.node, []).append(i)
    for group in at_station.values():
        found.extend((i, j) for k, i in enumerate(group) for j in group[k + 1:]
                     if uav[i] != uav[j])
    return sorted(found)


class _Leg(NamedTuple):
    """A leg of a plan: its drone, departure and arrival events and its leg key."""

    uav: int
    depart: int
    arrive: int
    key: tuple[int, int]


@dataclass
class _PlanEvents:
    """A plan's events, holds, legs, stays and endurance rows: what
    :func:`build_holding_problem` lays out before any conflict row."""

    const: list[float] = field(default_factory=lambda: [0.0])
    first: list[int] = field(default_factory=lambda: [0])
    last: list[int] = field(default_factory=lambda: [0])
    owner: list[tuple[int, int]] = field(default_factory=list)
    offsets: list[float] = field(default_factory=list)
    legs: list[_Leg] = field(default_factory=list)
    stays: list[Stay] = field(default_factory=list)
    linear: list[tuple[int, int]] = field(default_factory=list)
    linear_bounds: list[float] = field(default_factory=list)
    end_events: list[int] = field(default_factory=list)

    def event(self, c: float, a: int, b: int) -> int:
        """A new event ``c + sum(h[a:b])``; its index."""
        self.const.append(c)
        self.first.append(a)
        self.last.append(b)
        return len(self.const) - 1


def _plan_events(problem, plan, cache, rules) -> _PlanEvents:
    """The events of ``plan``'s timelines (eq. 7), in ``rules.mode``: see
    :func:`build_holding_problem`."""
    grid = rules.mode == "grid"
    dt = float(rules.dt_s)

    def span(seconds: float) -> float:
        return math.ceil(seconds / dt - 1e-9) * dt if grid else seconds

    m = problem.n_stations
    out = _PlanEvents()
    endurance = float(problem.endurance_s)
    for r, route in enumerate(plan.routes):
        nodes = [route.start, *route.stops, route.end]
        g0 = len(out.owner)
        t = 0.0
        arrive = 0  # the origin: parked at the start from time 0
        slack = 0.0  # rounding spent at the current node (grid mode)
        sortie_start = None
        for p, (a, b) in enumerate(zip(nodes[:-1], nodes[1:], strict=True)):
            out.owner.append((r, p - 1))  # the hold at node p: -1 before take-off
            out.offsets.append(slack)
            dep = out.event(t, g0, g0 + p + 1)
            kind = "start" if p == 0 else ("task" if a >= m else "recharge")
            out.stays.append(Stay(r, a, arrive, dep, kind))
            if a < m:
                sortie_start = dep
            flight = cache.leg((a, b)).duration_s
            t += span(flight)
            arrive = out.event(t, g0, g0 + p + 1)
            out.legs.append(_Leg(r, dep, arrive, (a, b)))
            if b < m and np.isfinite(endurance):
                # the sortie ends on landing: real landing = the event minus the rounding
                out.linear.append((arrive, sortie_start))
                out.linear_bounds.append(endurance + span(flight) - flight)
            slack = span(flight) - flight
            if p < len(nodes) - 2:
                stay = float(problem.work_s[b - m]) if b >= m else float(problem.swap_s)
                t += span(stay)
                slack += span(stay) - stay
        out.stays.append(Stay(r, nodes[-1], arrive, None, "end"))
        out.end_events.append(arrive)
    return out


@dataclass
class _Rows:
    """The disjunctions of a holding problem as they are added."""

    rows: list[tuple[int, int, int, int]] = field(default_factory=list)
    bounds: list[tuple[float, float]] = field(default_factory=list)
    kinds: list[str] = field(default_factory=list)
    labels: list[str] = field(default_factory=list)

    def add(self, row, bound, kind: str, label: str) -> None:
        """One disjunction ``E[x1] - E[y1] <= c1 or E[x2] - E[y2] <= c2``."""
        self.rows.append(row)
        self.bounds.append(bound)
        self.kinds.append(kind)
        self.labels.append(label)


def _concurrency(events: _PlanEvents, hovers: list[Stay], reach_s: float
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Which legs fly, and which legs fly while a drone hovers, within ``reach_s`` of each
    other at zero holds: bool ``(legs, legs)`` and ``(legs, hovers)``.

    A pair left out keeps its disjunctions at zero holds: every forbidden offset of two
    legs lies within ``[-T_b - B, T_a + B]`` (the offsets at which both fly, widened by
    the buffer ``B``) and every window of a leg near a hover within ``[-B, T + B]`` of
    its departure, so two movements whose times at zero holds lie more than ``eps + B``
    apart meet each of their rows with room to spare.
    """
    const = np.asarray(events.const)
    start = const[[leg.depart for leg in events.legs]]
    end = const[[leg.arrive for leg in events.legs]]
    legs = (start[:, None] <= end[None, :] + reach_s) & (start[None, :] <= end[:, None]
                                                         + reach_s)
    if not hovers:
        return legs, np.zeros((len(start), 0), dtype=bool)
    arrive = const[[s.arrive for s in hovers]]
    depart = const[[s.depart for s in hovers]]
    return legs, (start[:, None] <= depart[None, :] + reach_s) & (
        arrive[None, :] <= end[:, None] + reach_s)


def _leg_leg_rows(out: _Rows, legs: list[_Leg], pairs, sets, eps: float, name) -> None:
    """Leg against leg: the offset ``D_b - D_a`` outside every forbidden interval."""
    for (i, j), intervals in zip(pairs, sets, strict=True):
        (ua, da, _, ka), (ub, db, _, kb) = legs[i], legs[j]
        for lo, hi in intervals:
            out.add((db, da, da, db), (lo - eps, -(hi + eps)), "leg-leg",
                    f"u{ua}:{name(ka)} / u{ub}:{name(kb)}")


def _leg_hover_rows(out: _Rows, events: _PlanEvents, hovers: list[Stay], mask: np.ndarray,
                    cache, terminal_xyz: np.ndarray, rules, ids, name, check_time) -> None:
    """Leg against a hover at a task: the leg near the point during ``[D + u, D + v]``;
    ``mask`` ``(legs, hovers)``: the pairs to look at (a broad phase narrows them)."""
    grid = rules.mode == "grid"
    dt = float(rules.dt_s)
    eps = dt if grid else EPS_S
    hover_xyz = np.array([terminal_xyz[s.node] for s in hovers]).reshape(-1, 3)
    legs = events.legs
    # the broad phase of the masked pairs at once
    near_all = cache.near_points([leg.key for leg in legs], hover_xyz, rules, mask=mask)
    for k in np.flatnonzero(near_all.any(axis=1)).tolist():
        check_time()
        r, dep, _, key = legs[k]
        near = near_all[k]
        near[near] = cache.near_segments(key, hover_xyz[near], rules)  # segments' boxes
        for h in np.flatnonzero(near):
            s = hovers[h]
            point = terminal_xyz[s.node]
            if grid:
                windows = [(u * dt, v * dt) for u, v in
                           _runs(cache.grid_hover_steps(key, point, rules))]
            else:
                windows = cache.hover_window(key, point, rules)
            for u, v in windows:
                out.add((dep, s.arrive, s.depart, dep), (-v - eps, u - eps), "leg-hover",
                        f"u{r}:{name(key)} / u{s.uav}:{ids[s.node]}")


def _stay_rows(out: _Rows, stays: list[Stay], terminal_xyz: np.ndarray, rules, ids) -> None:
    """Hover against hover (rule a), and one drone per station at a time; under a
    temporal buffer ``B`` the two stays keep ``B`` apart (in grid mode: whole steps)."""
    grid = rules.mode == "grid"
    dt = float(rules.dt_s)
    buffer_s = float(rules.time_buffer_s)
    if grid and buffer_s > 0:
        buffer_s = math.ceil(buffer_s / dt - 1e-9) * dt
    gap = (dt if grid else EPS_S) + buffer_s
    for i, j in _stay_pairs(stays, terminal_xyz, rules):
        one, other = stays[i], stays[j]
        kind = "hover-hover" if one.kind == "task" else "station"
        label = f"u{one.uav}:{ids[one.node]} / u{other.uav}:{ids[other.node]}"
        if one.depart is None and other.depart is None:
            raise ValueError(f"two drones end at station '{ids[one.node]}'")
        a, b = one, other
        if a.depart is None or b.kind == "start":
            a, b = b, a  # now b ends there or a is the parked start: a must leave first
        if a.kind == "start" or b.depart is None:
            out.add((a.depart, b.arrive, a.depart, b.arrive), (-gap, -gap), kind, label)
        else:
            out.add((a.depart, b.arrive, b.depart, a.arrive), (-gap, -gap), kind, label)


def build_holding_problem(problem, plan, cache, terminal_xyz: np.ndarray, rules,
                          hold_cap_s: float | None = None, makespan_weight: float = 0.0,
                          deadline: float | None = None,
                          concurrent_only: bool = False) -> HoldingProblem:
    """The holding-time assignment of an upper-level plan, in ``rules.mode``.

    In ``exact`` mode, event times are the plan's own and conflicts are the continuous
    forbidden intervals of :mod:`mctp.geometry.conflicts.offsets`. In ``grid`` mode (the paper's
    state-time graph) every flight, work and swap time is rounded up to whole
    ``rules.dt_s`` steps (the drone hovers at the node for the rest, recorded as
    ``hold_offset_s``), holds are whole steps, and two movements conflict when the grid
    sees them within the separation at one step: leg pairs by
    :func:`~mctp.geometry.conflicts.grid.grid_forbidden_offsets`, leg against hover by
    :func:`~mctp.geometry.conflicts.grid.grid_leg_hover_steps`, and stays at one step.

    Parameters
    ----------
    problem, plan
        The upper level (:class:`mctp.models.upper.AllocationProblem`) and its plan.
    cache
        A :class:`mctp.geometry.conflicts.offsets.ForbiddenOffsetCache` over leg keys
        ``(k, j)`` (terminal indices).
    terminal_xyz
        ``(m + n, 3)`` terminal positions.
    rules
        The scenario's :class:`mctp.scenario.definition.ConflictRules`.
    hold_cap_s
        Bound on any single hold; default twice the longest drone timeline.
    makespan_weight
        See :class:`HoldingProblem`.
    deadline
        ``time.perf_counter()`` value past which the build stops (checked every
        :data:`PAIRS_PER_STEP` leg pairs and every leg against the hovers); ``None``: none.
    concurrent_only
        ``exact`` mode: only the leg-leg and leg-hover disjunctions of movements whose
        times at zero holds come within :data:`CONCURRENT_REACH_S` (plus the buffer) of
        each other (every stay and endurance row kept). Zero holds break the same rows of
        it as of the whole problem (:func:`_concurrency` says why), so
        :func:`check_holds` of zero holds on it is that of the whole problem, for a
        fraction of the build (at 200 tasks a plan's legs fly at the same time as few
        of the legs near them). Ignored in ``grid`` mode.

    Raises
    ------
    OutOfTimeError
        Past ``deadline``.
    """

    def check_time() -> None:
        if deadline is not None and time.perf_counter() > deadline:
            raise OutOfTimeError(f"holding problem of {len(plan.routes)} routes: time is up")

    grid = rules.mode == "grid"
    dt = float(rules.dt_s)
    eps = dt if grid else EPS_S
    ids = problem.station_ids + problem.task_ids
    events = _plan_events(problem, plan, cache, rules)
    legs = events.legs
    horizon = max(events.const)
    cap = 2.0 * horizon + 2.0 * eps if hold_cap_s is None else float(hold_cap_s)
    if grid:
        cap = math.floor(cap / dt + 1e-9) * dt
    out = _Rows()

    def name(key):
        return f"{ids[key[0]]}->{ids[key[1]]}"

    hovers = [s for s in events.stays if s.kind == "task"]
    hover_uav = np.array([s.uav for s in hovers], dtype=np.int64)
    hover_mask = hover_uav[None, :] != np.array([leg.uav for leg in legs],
                                                dtype=np.int64)[:, None]
    leg_mask = None
    if concurrent_only and not grid:
        leg_mask, concurrent_hovers = _concurrency(
            events, hovers, CONCURRENT_REACH_S + float(rules.time_buffer_s))
        hover_mask &= concurrent_hovers
    # leg against leg: the offset D_b - D_a outside every forbidden interval [lo, hi];
    # legs whose boxes (grown by the separation) do not overlap never come close
    pairs = _close_leg_pairs(legs, cache, rules, leg_mask)
    if grid:
        sets = [[(lo * dt, hi * dt) for lo, hi in
                 _runs(cache.grid_steps(legs[i].key, legs[j].key, rules))] for i, j in pairs]
    else:
        keys = [(legs[i].key, legs[j].key) for i, j in pairs]
        step = len(keys) if deadline is None else PAIRS_PER_STEP
        sets = []
        for k in range(0, len(keys), max(step, 1)):
            check_time()
            sets.extend(cache.offsets_many(keys[k:k + step], rules))
    _leg_leg_rows(out, legs, pairs, sets, eps, name)
    _leg_hover_rows(out, events, hovers, hover_mask, cache, terminal_xyz, rules, ids, name,
                    check_time)
    _stay_rows(out, events.stays, terminal_xyz, rules, ids)
    return HoldingProblem(
        uav_ids=tuple(f"u{route.start + 1}" for route in plan.routes),
        hold_owner=np.array(events.owner, dtype=np.int64).reshape(-1, 2),
        event_const=np.array(events.const), event_first=np.array(events.first),
        event_last=np.array(events.last),
        disjunctions=np.array(out.rows, dtype=np.int64).reshape(-1, 4),
        bounds=np.array(out.bounds).reshape(-1, 2), kinds=tuple(out.kinds),
        labels=tuple(out.labels), hold_cap_s=cap, horizon_s=horizon, mode=rules.mode,
        dt_s=dt, linear=np.array(events.linear, dtype=np.int64).reshape(-1, 2),
        linear_bounds=np.array(events.linear_bounds),
        end_events=np.array(events.end_events, dtype=np.int64),
        hold_offset_s=np.array(events.offsets), makespan_weight=float(makespan_weight),
        concurrent_only=leg_mask is not None)
