"""The upper level: an extended multiple travelling salesman problem (paper eqs. 1-5).

Stations ``0 .. m-1`` each hold one parked drone at the start; tasks are terminals
``m .. m+n-1``. A flying drone leaves its station, serves tasks in order, may land at
any station to swap its battery (``swap_s``) and fly on, and ends at a station. Every
station ends up holding exactly one drone, so the end stations of the drones that fly
are a permutation of their start stations (idle drones stay where they are). Every
sortie, take-off to landing, fits ``endurance_s`` (flight + work + hold).

Objective F = q1 f1 + q2 f2/D + q3 f3/T + q4 f4/T with f1 the drones that fly, f2 the
total flight distance, f3 the makespan (the longest drone's flight + work + swap +
hold time), f4 the total holding. The normalisation makes every term dimensionless:
q1 is the price of one drone, ``D`` is the sum over tasks of the shortest leg into each
task (a lower bound on f2), and ``T`` is the makespan lower bound (total work plus those
shortest legs' times, shared by the whole fleet of m drones). With k drones the makespan
term is about q3 m / k, so a drone pays for itself while q3 m / k^2 exceeds q1 plus its
extra distance: on paper-virtual (m = 10) q1 = 0.05 flies about 8-10 drones and q1 = 0.5
about 4-5. The raw f1..f4 are always reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from mctp.domain.types import ObjectiveWeights
from mctp.errors import InputError
from mctp.support.frozen_arrays import read_only


@dataclass(frozen=True)
class AllocationProblem:
    """Immutable data of the upper level.

    Parameters
    ----------
    station_ids, task_ids
        Ids; terminal ``k`` is ``station_ids[k]`` for ``k < m`` and then the tasks.
    distance_m, time_s
        ``(m+n, m+n)`` flight distance and time between terminals.
    work_s
        ``(n,)`` work time of each task.
    endurance_s
        Longest sortie; ``inf`` for none.
    swap_s
        Battery swap time at a recharge stop.
    weights
        q1..q4.
    min_uavs, max_uavs
        Bounds on how many drones fly (``max_uavs`` defaults to ``m``).
    closed
        When true every drone returns to its own start station (the TSPLIB case).
    """

    station_ids: tuple[str, ...]
    task_ids: tuple[str, ...]
    distance_m: np.ndarray
    time_s: np.ndarray
    work_s: np.ndarray
    endurance_s: float = math.inf
    swap_s: float = 0.0
    weights: ObjectiveWeights = field(default_factory=ObjectiveWeights)
    min_uavs: int = 1
    max_uavs: int | None = None
    closed: bool = False

    def __post_init__(self) -> None:
        m, n = len(self.station_ids), len(self.task_ids)
        object.__setattr__(self, "station_ids", tuple(self.station_ids))
        object.__setattr__(self, "task_ids", tuple(self.task_ids))
        object.__setattr__(self, "distance_m", read_only(self.distance_m))
        object.__setattr__(self, "time_s", read_only(self.time_s))
        object.__setattr__(self, "work_s", read_only(self.work_s))
        if m == 0:
            raise InputError("upper level: at least one station is needed")
        if n == 0:
            raise InputError("upper level: at least one task is needed")
        for name in ("distance_m", "time_s"):
            arr = getattr(self, name)
            if arr.shape != (m + n, m + n):
                raise InputError(f"upper level: {name} must be {(m + n, m + n)}, got {arr.shape}")
            if not np.isfinite(arr).all() or (arr < 0).any():
                raise InputError(f"upper level: {name} must be finite and >= 0")
        if self.work_s.shape != (n,) or (self.work_s < 0).any():
            raise InputError("upper level: work_s must be n values >= 0")
        max_uavs = m if self.max_uavs is None else int(self.max_uavs)
        for name, value in (("min_uavs", self.min_uavs), ("max_uavs", max_uavs)):
            if value > m:
                raise InputError(f"upper level: {name} = {value} is more than the {m} stations "
                                 "(one drone each)")
        if not 1 <= self.min_uavs <= max_uavs:
            raise InputError(f"upper level: need 1 <= min_uavs <= max_uavs, got min_uavs = "
                             f"{self.min_uavs}, max_uavs = {max_uavs}")
        if self.min_uavs > n:
            raise InputError(f"upper level: {self.min_uavs} drones cannot all have one of "
                             f"{n} tasks")
        object.__setattr__(self, "max_uavs", max_uavs)

    # ---------------------------------------------------------------- sizes and scales

    @property
    def n_stations(self) -> int:
        """m: stations, one parked drone each."""
        return len(self.station_ids)

    @property
    def n_tasks(self) -> int:
        """n: tasks."""
        return len(self.task_ids)

    @property
    def distance_scale(self) -> float:
        """D: sum over tasks of the shortest leg into each task (a lower bound on f2)."""
        m = self.n_stations
        d = np.array(self.distance_m[:, m:])
        np.fill_diagonal(d[m:], np.inf)
        return max(float(d.min(axis=0).sum()), 1e-9)

    @property
    def time_scale(self) -> float:
        """T: total work plus shortest legs into tasks, shared by the fleet."""
        m = self.n_stations
        t = np.array(self.time_s[:, m:])
        np.fill_diagonal(t[m:], np.inf)
        return max(float((t.min(axis=0).sum() + self.work_s.sum()) / self.max_uavs), 1e-9)

    def objective(self, f1: float, f2: float, f3: float, f4: float) -> float:
        """F from the raw objectives, on the documented normalisation."""
        w = self.weights
        return (w.q1 * f1 + w.q2 * f2 / self.distance_scale
                + w.q3 * f3 / self.time_scale + w.q4 * f4 / self.time_scale)

    @classmethod
    def from_flight_data(cls, scenario, data, **kwargs) -> AllocationProblem:
        """The upper level of a scenario from its flight data matrices (and its fleet
        bounds, unless ``min_uavs`` / ``max_uavs`` are given)."""
        fleet = getattr(scenario, "fleet", None)
        if fleet is not None:
            kwargs.setdefault("min_uavs", fleet.min_uavs)
            kwargs.setdefault("max_uavs", fleet.max_uavs)
        return cls(
            station_ids=tuple(s.id for s in scenario.stations),
            task_ids=tuple(t.id for t in scenario.tasks),
            distance_m=data.distance_m, time_s=data.time_s,
            work_s=np.array([t.work_s for t in scenario.tasks]),
            endurance_s=scenario.uav.endurance_s, swap_s=scenario.uav.swap_s,
            weights=scenario.objective, **kwargs)


@dataclass(frozen=True)
class UavRoute:
    """One flying drone: its start station, its stops in order, its end station.

    ``stops`` holds terminal indices: tasks (``>= m``) and recharge stations (``< m``).
    """

    start: int
    stops: tuple[int, ...]
    end: int

    def __post_init__(self) -> None:
        object.__setattr__(self, "stops", tuple(int(s) for s in self.stops))


@dataclass(frozen=True)
class AllocationPlan:
    """The routes of the drones that fly."""

    routes: tuple[UavRoute, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "routes", tuple(self.routes))


@dataclass(frozen=True)
class Evaluation:
    """The evaluator's verdict on a plan: feasibility, raw objectives and F."""

    feasible: bool
    violations: tuple[str, ...]
    f1_uavs: int
    f2_distance_m: float
    f3_makespan_s: float
    f4_hold_s: float
    F: float
    uav_times_s: tuple[float, ...]
    uav_distances_m: tuple[float, ...]
    sorties_s: tuple[tuple[float, ...], ...]

    def as_dict(self) -> dict:
        """The objective block of a plan file."""
        return {"F": self.F, "f1_uavs": self.f1_uavs, "f2_distance_m": self.f2_distance_m,
                "f3_makespan_s": self.f3_makespan_s, "f4_hold_s": self.f4_hold_s}


def evaluate(problem: AllocationProblem, plan: AllocationPlan,
             holds_s: dict[tuple[int, int], float] | None = None) -> Evaluation:
    """Score a plan: the single source of truth for feasibility and objective.

    Parameters
    ----------
    problem
        The upper level.
    plan
        The routes of the drones that fly.
    holds_s
        Optional holding per (route index, stop position), position -1 being before
        take-off; from the lower level. Holds count in sorties and in f3 and f4.
    """
    holds_s = holds_s or {}
    m, n = problem.n_stations, problem.n_tasks
    dist, time = problem.distance_m, problem.time_s
    violations: list[str] = []
    served = np.zeros(n, dtype=int)
    starts, ends = [], []
    uav_times, uav_dists, sorties = [], [], []
    total_hold = 0.0
    for r, route in enumerate(plan.routes):
        label = f"uav from station '{problem.station_ids[route.start]}'" \
            if 0 <= route.start < m else f"route {r}"
        if not (0 <= route.start < m and 0 <= route.end < m):
            violations.append(f"{label}: start and end must be stations")
            continue
        starts.append(route.start)
        ends.append(route.end)
        if problem.closed and route.end != route.start:
            violations.append(f"{label}: must return to its start station")
        nodes = [route.start, *route.stops, route.end]
        if any(not 0 <= v < m + n for v in nodes):
            violations.append(f"{label}: stop outside 0..{m + n - 1}")
            continue
        if not any(v >= m for v in route.stops):
            violations.append(f"{label}: flies but serves no task")
        hold0 = holds_s.get((r, -1), 0.0)
        total = hold0
        sortie = 0.0
        route_sorties = []
        distance = 0.0
        for pos, (a, b) in enumerate(zip(nodes[:-1], nodes[1:], strict=True)):
            distance += dist[a, b]
            sortie += time[a, b]
            total += time[a, b]
            if b >= m:  # a task: work, then any hold
                served[b - m] += 1
                stay = problem.work_s[b - m] + holds_s.get((r, pos), 0.0)
                sortie += stay
                total += stay
            elif pos < len(nodes) - 2:  # a recharge stop
                route_sorties.append(sortie)
                sortie = 0.0
                total += problem.swap_s + holds_s.get((r, pos), 0.0)
        route_sorties.append(sortie)
        for k, s in enumerate(route_sorties):
            if s > problem.endurance_s + 1e-6:
                violations.append(f"{label}: sortie {k + 1} takes {s:.1f} s, over the endurance "
                                  f"{problem.endurance_s:g} s")
        total_hold += sum(v for (rr, _), v in holds_s.items() if rr == r)
        uav_times.append(total)
        uav_dists.append(distance)
        sorties.append(tuple(route_sorties))
    for r, route in enumerate(plan.routes):
        for v in route.stops:
            if 0 <= v < m and v not in starts:
                violations.append(f"route {r}: recharge at station '{problem.station_ids[v]}' "
                                  "where an idle drone is parked")
    if len(set(starts)) != len(starts):
        violations.append("two drones start at the same station")
    if sorted(ends) != sorted(starts):
        violations.append("end stations must be distinct and vacated by the drones that fly "
                          "(a permutation of their start stations)")
    for k in np.flatnonzero(served != 1):
        violations.append(f"task '{problem.task_ids[k]}' served {served[k]} times, not once")
    f1 = len(plan.routes)
    if not problem.min_uavs <= f1 <= problem.max_uavs:
        violations.append(f"{f1} drones fly; allowed {problem.min_uavs}..{problem.max_uavs}")
    f2 = float(sum(uav_dists))
    f3 = float(max(uav_times, default=0.0))
    F = problem.objective(f1, f2, f3, total_hold)
    return Evaluation(not violations, tuple(violations), f1, f2, f3, float(total_hold), F,
                      tuple(uav_times), tuple(uav_dists), tuple(sorties))


def unservable_tasks(problem: AllocationProblem) -> list[int]:
    """Tasks (0-based) that no sortie from a station to a station can serve alone."""
    m = problem.n_stations
    t = problem.time_s
    out = []
    for j in range(problem.n_tasks):
        best = t[:m, m + j].min() + problem.work_s[j] + t[m + j, :m].min()
        if best > problem.endurance_s + 1e-6:
            out.append(j)
    return out

