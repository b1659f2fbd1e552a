"""Schedules (timed plans): every flying drone's visits and trajectory, and its document.

A schedule gives each flying drone its visits in order (its start station, tasks,
recharge stations, its end station) with arrive, work, hold and depart times, and its
whole trajectory, hovering included. Times follow the state-time recursion of the
paper's eq. 7: depart = arrive + work + hold, and the next arrive = depart + the leg's
flight time. A recharge stop is a station visit in the middle with ``work_s = swap_s``.

Words: an *allocation* (:class:`~mctp.models.upper.AllocationPlan`) is the upper level's
answer (routes, recharge stops, end stations); a *schedule* (:class:`Schedule`) is an
allocation timed, held and flown; a *plan file* is a schedule's ``mctp.plan/1`` JSON
document (:meth:`Schedule.to_json` / :meth:`Schedule.save`, read back by
:func:`mctp.plans.plan_file.read_plan_file`). The paper's state-time graph of a
schedule is in :mod:`mctp.plans.state_time`.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mctp.errors import InputError
from mctp.geometry.city.georeference import Georef
from mctp.geometry.flight.trajectory import Trajectory, concatenate_trajectories, hover
from mctp.models.upper import AllocationPlan, AllocationProblem
from mctp.plans.plan_text import indented_json

PLAN_FORMAT = "mctp.plan/1"


@dataclass(frozen=True)
class Visit:
    """One stop of a drone: a station (start, recharge, end) or a task."""

    node: str
    kind: str
    arrive_s: float
    work_s: float
    hold_s: float
    depart_s: float | None

    def to_json(self) -> dict:
        """The visit as a plan-file dict."""
        return {"node": self.node, "kind": self.kind, "arrive_s": round(self.arrive_s, 6),
                "work_s": round(self.work_s, 6), "hold_s": round(self.hold_s, 6),
                "depart_s": None if self.depart_s is None else round(self.depart_s, 6)}


@dataclass(frozen=True)
class UavSchedule:
    """A flying drone's visits and its whole-timeline trajectory."""

    id: str
    visits: tuple[Visit, ...]
    trajectory: Trajectory

    @property
    def end_s(self) -> float:
        """When it lands at its end station."""
        return self.visits[-1].arrive_s


@dataclass(frozen=True)
class Schedule:
    """A timed plan: every flying drone's visits and trajectory, with its scores."""

    scenario: str
    upper: str
    lower: str
    seed: int | None
    objective: dict
    conflicts: dict
    uavs: tuple[UavSchedule, ...]
    stats: dict = field(default_factory=dict)
    georef: Georef | None = None
    #: :func:`mctp.scenario.fingerprint.scenario_fingerprint` of the scenario planned on ("":
    #: unknown).
    scenario_fingerprint: str = ""
    #: :func:`mctp.scenario.fingerprint.fingerprint_parts` of that scenario.
    scenario_parts: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """The ``mctp.plan/1`` document (with the city's ``crs``/``origin`` when it has one)."""
        doc = {"format": PLAN_FORMAT, "scenario": self.scenario,
               "scenario_fingerprint": self.scenario_fingerprint,
               "scenario_parts": self.scenario_parts, "upper": self.upper,
               "lower": self.lower, "seed": self.seed}
        if self.georef is not None:
            doc["georef"] = self.georef.to_json()
        doc.update({"objective": self.objective, "conflicts": self.conflicts,
                    "uavs": [{"id": u.id, "visits": [v.to_json() for v in u.visits],
                              "trajectory": u.trajectory.to_json()} for u in self.uavs],
                    "stats": self.stats})
        return doc

    def save(self, path: str | Path) -> Path:
        """Write the plan file (the text of ``json.dumps(self.to_json(), indent=1)``,
        :func:`mctp.plans.plan_text.indented_json`)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(indented_json(self.to_json()), encoding="utf-8")
        return path


def build_schedule(problem: AllocationProblem, plan: AllocationPlan, legs,
                   terminal_xyz: np.ndarray, holds_s: dict[tuple[int, int], float] | None = None,
                   **meta) -> Schedule:
    """Time a plan by eq. 7 and join its legs and hovers into trajectories.

    Parameters
    ----------
    problem, plan
        The upper level and its plan.
    legs
        ``legs(k, j) -> Trajectory`` from terminal ``k`` to ``j`` (times from departure).
    terminal_xyz
        ``(m + n, 3)`` positions of the terminals.
    holds_s
        Hold per (route index, stop position); position -1 is before take-off.
    meta
        ``scenario``, ``upper``, ``lower``, ``seed``, ``objective``, ``conflicts``, ``stats``.
    """
    holds_s = holds_s or {}
    m = problem.n_stations
    ids = problem.station_ids + problem.task_ids
    uavs = []
    for r, route in enumerate(plan.routes):
        nodes = [route.start, *route.stops, route.end]
        visits, parts = [], []
        hold0 = float(holds_s.get((r, -1), 0.0))
        t = 0.0
        depart = t + hold0
        visits.append(Visit(ids[route.start], "station", 0.0, 0.0, hold0, depart))
        parts.append(hover(terminal_xyz[route.start], 0.0, hold0))
        for pos, (a, b) in enumerate(zip(nodes[:-1], nodes[1:], strict=True)):
            leg = legs(a, b).shifted(depart)
            parts.append(leg)
            arrive = leg.end_s
            if pos == len(nodes) - 2:
                visits.append(Visit(ids[b], "station", arrive, 0.0, 0.0, None))
                break
            work = float(problem.work_s[b - m]) if b >= m else float(problem.swap_s)
            hold = float(holds_s.get((r, pos), 0.0))
            depart = arrive + work + hold
            visits.append(Visit(ids[b], "task" if b >= m else "station", arrive, work, hold,
                                depart))
            parts.append(hover(terminal_xyz[b], arrive, depart - arrive))
        uavs.append(UavSchedule(f"u{route.start + 1}", tuple(visits),
                                concatenate_trajectories(parts)))
    return Schedule(meta.get("scenario", ""), meta.get("upper", ""), meta.get("lower", "none"),
                    meta.get("seed"), meta.get("objective", {}), meta.get("conflicts", {}),
                    tuple(uavs), meta.get("stats", {}))


def allocation_plan(schedule: Schedule, problem: AllocationProblem) -> AllocationPlan:
    """The routes of a timed plan as an upper-level plan of ``problem`` (holds dropped).

    Raises
    ------
    InputError
        When a visit names a node the problem does not have, or a route does not start and
        end at a station.
    """
    from mctp.models.upper import UavRoute

    index = {name: k for k, name in enumerate(problem.station_ids + problem.task_ids)}
    m = problem.n_stations
    routes = []
    for u in schedule.uavs:
        nodes = []
        for v in u.visits:
            if v.node not in index:
                raise InputError(f"plan: uav '{u.id}' visits '{v.node}', which the scenario "
                                 "does not have")
            nodes.append(index[v.node])
        if len(nodes) < 2 or nodes[0] >= m or nodes[-1] >= m:
            raise InputError(f"plan: uav '{u.id}' must start and end at a station")
        routes.append(UavRoute(nodes[0], tuple(nodes[1:-1]), nodes[-1]))
    return AllocationPlan(tuple(routes))


def timelines(schedule: Schedule) -> list:
    """Each drone's :class:`mctp.geometry.conflicts.offsets.UavTimeline`: legs, hovers, stations.

    A drone is on a station from time 0 until it takes off, during a recharge stop, and
    from its landing at the end station to the end of the plan; it hovers at a task from
    arrival to departure; it flies a leg from one departure to the next arrival.
    """
    from mctp.geometry.conflicts.offsets import UavTimeline

    horizon = max((u.end_s for u in schedule.uavs), default=0.0)
    out = []
    for u in schedule.uavs:
        intervals = []
        for k, v in enumerate(u.visits):
            leave = horizon if v.depart_s is None else v.depart_s
            kind = "hover" if v.kind == "task" else "station"
            intervals.append((kind, v.node, v.arrive_s, leave))
            if v.depart_s is not None and k + 1 < len(u.visits):
                nxt = u.visits[k + 1]
                intervals.append(("leg", f"{v.node}->{nxt.node}", v.depart_s, nxt.arrive_s))
        out.append(UavTimeline(u.id, u.trajectory, tuple(intervals)))
    return out


def solver_records(stats: dict) -> tuple[dict, dict | None]:
    """The upper and lower levels' result records of a schedule's ``stats``.

    Plan files hold them nested (``stats["upper"]``, ``stats["lower"]``, see
    :meth:`mctp.solvers.results.Result.to_record`); older files held flat keys
    (``status``, ``upper_runtime_s``, ``lower_status``, ``lower_gap``, ...), read here
    into the same shape. The lower record is ``None`` when no lower level ran.
    """
    stats = stats if isinstance(stats, dict) else {}
    upper, lower = stats.get("upper"), stats.get("lower")
    if isinstance(upper, dict):
        return upper, lower if isinstance(lower, dict) else None
    upper = {"solver": None, "status": stats.get("upper_status", stats.get("status")),
             "runtime_s": stats.get("upper_runtime_s"), "iterations": stats.get("iterations"),
             "history": stats.get("history") or [], "extras": {}}
    if "lower_status" not in stats:
        return upper, None
    lower = {"solver": None, "status": stats.get("lower_status"),
             "runtime_s": stats.get("lower_runtime_s"), "objective": stats.get("lower_objective"),
             "bound": stats.get("lower_bound"), "gap": stats.get("lower_gap"),
             "extras": {"disjunctions": stats.get("disjunctions")}}
    return upper, lower


#: Names defined in other modules, importable from this one too.
_MOVED = {"load_schedule": "mctp.plans.plan_file", "read_plan_file": "mctp.plans.plan_file",
          "StateTimeGraph": "mctp.plans.state_time",
          "state_time_graph": "mctp.plans.state_time", "GROUND": "mctp.plans.state_time",
          "FLYING": "mctp.plans.state_time", "WORKING": "mctp.plans.state_time",
          "HOLDING": "mctp.plans.state_time", "STATE_NAMES": "mctp.plans.state_time"}


def __getattr__(name: str):
    if name in _MOVED:
        return getattr(importlib.import_module(_MOVED[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
