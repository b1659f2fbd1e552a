"""Timed plans (schedules) and the ``mctp.plan/1`` JSON file.

A schedule gives each flying drone its visits in order (its start station, tasks,
recharge stations, its end station) with arrive, work, hold and depart times, and its
whole trajectory, hovering included. Times follow the state-time recursion of the
paper's eq. 7: depart = arrive + work + hold, and the next arrive = depart + the leg's
flight time. A recharge stop is a station visit in the middle with ``work_s = swap_s``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from mctp.errors import InputError
from mctp.geometry.trajectory import Trajectory, concatenate_trajectories, hover
from mctp.models.upper import AllocationPlan, AllocationProblem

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
    #: :func:`mctp.fingerprint.scenario_fingerprint` of the scenario planned on ("": unknown).
    scenario_fingerprint: str = ""
    #: :func:`mctp.fingerprint.fingerprint_parts` of that scenario.
    scenario_parts: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """The ``mctp.plan/1`` document."""
        return {"format": PLAN_FORMAT, "scenario": self.scenario,
                "scenario_fingerprint": self.scenario_fingerprint,
                "scenario_parts": self.scenario_parts, "upper": self.upper,
                "lower": self.lower, "seed": self.seed, "objective": self.objective,
                "conflicts": self.conflicts,
                "uavs": [{"id": u.id, "visits": [v.to_json() for v in u.visits],
                          "trajectory": u.trajectory.to_json()} for u in self.uavs],
                "stats": self.stats}

    def save(self, path: str | Path) -> Path:
        """Write the plan file."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(self.to_json(), indent=1), encoding="utf-8")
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


def load_schedule(path: str | Path) -> Schedule:
    """Read a ``mctp.plan/1`` file; errors name the file and the entity."""
    path = Path(path)
    where = path.name
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{where}: malformed JSON: {exc}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None
    except RecursionError:
        raise InputError(f"{where}: malformed JSON: nested too deeply") from None
    if not isinstance(doc, dict) or doc.get("format") != PLAN_FORMAT:
        raise InputError(f"{where}: format must be '{PLAN_FORMAT}'")
    for key in ("objective", "conflicts", "stats"):
        if doc.get(key) is not None and not isinstance(doc[key], dict):
            raise InputError(f"{where}: {key} must be an object, got "
                             f"{type(doc[key]).__name__}")
    fingerprint, parts = doc.get("scenario_fingerprint") or "", doc.get("scenario_parts") or {}
    if not isinstance(fingerprint, str):
        raise InputError(f"{where}: scenario_fingerprint must be a string")
    if not isinstance(parts, dict) or not all(isinstance(v, str) for v in parts.values()):
        raise InputError(f"{where}: scenario_parts must be an object of strings")
    uavs_doc = doc.get("uavs")
    if not isinstance(uavs_doc, list):
        raise InputError(f"{where}: uavs must be a list")
    uavs = []
    for k, u in enumerate(uavs_doc):
        label = f"{where}: uavs[{k}]" + (f" (id '{u.get('id')}')" if isinstance(u, dict) else "")
        if not isinstance(u, dict) or not isinstance(u.get("id"), str):
            raise InputError(f"{label}: must be an object with a string id")
        visits_doc = u.get("visits")
        if not isinstance(visits_doc, list) or len(visits_doc) < 2:
            raise InputError(f"{label}: visits must list at least a start and an end")
        visits = []
        for v_k, v in enumerate(visits_doc):
            vl = f"{label}: visits[{v_k}]"
            if not isinstance(v, dict):
                raise InputError(f"{vl}: must be an object")
            try:
                node, kind = str(v["node"]), str(v["kind"])
                numbers = [float(v[key]) for key in ("arrive_s", "work_s", "hold_s")]
                depart = None if v.get("depart_s") is None else float(v["depart_s"])
            except (KeyError, TypeError, ValueError, OverflowError) as exc:
                raise InputError(f"{vl}: missing or bad field {exc}") from None
            if kind not in ("station", "task"):
                raise InputError(f"{vl}: kind must be 'station' or 'task', got '{kind}'")
            if not all(math.isfinite(x) for x in numbers) or (
                    depart is not None and not math.isfinite(depart)):
                raise InputError(f"{vl}: times must be finite numbers")
            visits.append(Visit(node, kind, *numbers, depart))
        try:
            traj = Trajectory.from_json(u.get("trajectory"), source=f"{label}: trajectory")
        except (ValueError, InputError) as exc:
            raise InputError(str(exc)) from None
        except (OverflowError, TypeError) as exc:  # e.g. an integer too large for a float
            raise InputError(f"{label}: trajectory: bad number: {exc}") from None
        uavs.append(UavSchedule(u["id"], tuple(visits), traj))
    return Schedule(str(doc.get("scenario", "")), str(doc.get("upper", "")),
                    str(doc.get("lower", "")), doc.get("seed"), doc.get("objective") or {},
                    doc.get("conflicts") or {}, tuple(uavs), doc.get("stats") or {},
                    fingerprint, parts)


def timelines(schedule: Schedule) -> list:
    """Each drone's :class:`mctp.geometry.conflicts.UavTimeline`: legs, hovers, stations.

    A drone is on a station from time 0 until it takes off, during a recharge stop, and
    from its landing at the end station to the end of the plan; it hovers at a task from
    arrival to departure; it flies a leg from one departure to the next arrival.
    """
    from mctp.geometry.conflicts import UavTimeline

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


#: States of the paper's state-time graph (Fig. 2), per drone and time step.
GROUND, FLYING, WORKING, HOLDING = 0, 1, 2, 3
STATE_NAMES = ("ground", "flying", "working", "holding")


@dataclass(frozen=True)
class StateTimeGraph:
    """The paper's state-time graph: every drone's state and position at each ``dt_s`` step.

    ``states[u, k]`` is one of :data:`GROUND` (on a station: parked, recharging, landed,
    or holding before take-off), ``FLYING``, ``WORKING`` (at a task, its work time) and
    ``HOLDING`` (at a task after the work); ``positions[u, k]`` is where it is and
    ``waypoints[u, k]`` the task it hovers at (-1 elsewhere).
    """

    uav_ids: tuple[str, ...]
    dt_s: float
    times_s: np.ndarray
    states: np.ndarray
    positions: np.ndarray
    waypoints: np.ndarray

    def grid_conflicts(self, rules) -> list[tuple[str, str, int, str]]:
        """Conflicts at equal steps: ``(uav_a, uav_b, step, rule)``.

        Rule (a): two drones on the same task waypoint at the same step. Rule (b): two
        airborne drones closer than the separation (sphere or cylinder) at the same step.
        """
        out = []
        airborne = self.states != GROUND
        n = len(self.uav_ids)
        for i in range(n):
            for j in range(i + 1, n):
                both = airborne[i] & airborne[j]
                d = self.positions[i] - self.positions[j]
                if rules.shape == "cylinder":
                    close = (np.hypot(d[:, 0], d[:, 1]) < rules.separation_m) & (
                        np.abs(d[:, 2]) < rules.vertical_separation_m)
                else:
                    close = np.linalg.norm(d, axis=1) < rules.separation_m
                same = (self.waypoints[i] >= 0) & (self.waypoints[i] == self.waypoints[j])
                for k in np.flatnonzero(both & same):
                    out.append((self.uav_ids[i], self.uav_ids[j], int(k), "a"))
                for k in np.flatnonzero(both & close & ~same):
                    out.append((self.uav_ids[i], self.uav_ids[j], int(k), "b"))
        return out


def state_time_graph(schedule: Schedule, dt_s: float = 10.0) -> StateTimeGraph:
    """Sample a schedule every ``dt_s`` into the paper's state-time graph."""
    horizon = max((u.end_s for u in schedule.uavs), default=0.0)
    times = np.arange(0.0, horizon + dt_s, dt_s)
    n = len(schedule.uavs)
    states = np.zeros((n, len(times)), dtype=np.int8)
    waypoints = np.full((n, len(times)), -1, dtype=np.int64)
    names: dict[str, int] = {}
    for u_k, u in enumerate(schedule.uavs):
        for k, v in enumerate(u.visits):
            if v.depart_s is not None and k + 1 < len(u.visits):
                flying = (times >= v.depart_s) & (times < u.visits[k + 1].arrive_s)
                states[u_k, flying] = FLYING
            if v.kind == "task" and v.depart_s is not None:
                code = names.setdefault(v.node, len(names))
                work = (times >= v.arrive_s) & (times < v.arrive_s + v.work_s)
                hold = (times >= v.arrive_s + v.work_s) & (times < v.depart_s)
                states[u_k, work] = WORKING
                states[u_k, hold] = HOLDING
                waypoints[u_k, work | hold] = code
    positions = np.stack([u.trajectory.position_at(times) for u in schedule.uavs]) if n else \
        np.zeros((0, len(times), 3))
    return StateTimeGraph(tuple(u.id for u in schedule.uavs), dt_s, times, states, positions,
                          waypoints)
