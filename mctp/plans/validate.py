"""An independent check of a timed plan against its scenario.

It shares nothing with the solvers or the conflict-set code: from the scenario and the
plan's own visits and trajectories it re-derives every rule by direct computation and
dense sampling (shapely for the buildings, numpy for the rest):

- every task served exactly once, with its work time;
- consistent times (depart = arrive + work + hold, holds >= 0, time moving forward);
- the trajectory at each node while the drone is there;
- every sortie (take-off to landing) within the endurance; recharge stops >= swap_s;
- start and end stations distinct across drones, ends not held by idle drones, and one
  drone per station at a time;
- no trajectory point inside a building (the path sampled every ``step_m`` metres);
- speed limits between samples, and the thrust the samples' accelerations need within the
  UAV's thrust range;
- separation between every pair of drones, sampled every ``dt_s`` (0.1 s) while both fly
  or hover at tasks (rule (b) with the scenario's sphere or cylinder); under a temporal
  buffer ``B`` (``[conflicts] time_buffer_s``) the separation must hold under every
  relative shift of two drones' timelines within ``[-B, B]`` (sampled in steps of
  ``dt_s``: drone A at ``t`` against drone B at ``t + k dt_s`` for every ``|k dt_s| <= B``,
  over time windows whose boxes come within the separation), and two stays on one
  station keep ``B`` apart in time;
- the reported f1..f4 against what the plan itself adds up to.

Any plan the reader accepts gets a report, however broken: absurd numbers (huge times
or coordinates) become violations, and a path or a horizon too long to sample densely
is reported as such instead of being sampled.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass
from numbers import Real

import numpy as np
import shapely

from mctp.domain.types import within
from mctp.errors import InputError

#: Allowed slack on times (s), positions (m) and speeds (relative).
TIME_TOL_S = 1e-3
POS_TOL_M = 1e-3
SPEED_TOL = 0.02
#: Gravitational acceleration (m/s^2), as the UAV's thrust limits assume.
GRAVITY = 9.81
#: Most path points sampled per drone against the buildings (beyond: vertices only).
MAX_PATH_SAMPLES = 5_000_000
#: Most separation sample times (beyond: not sampled, reported).
MAX_SEPARATION_STEPS = 20_000_000
#: Sample times per block of the separation check (bounds its memory).
SEPARATION_CHUNK = 20_000


@dataclass(frozen=True)
class Violation:
    """One broken rule, naming the drones, the node and the time where it applies."""

    rule: str
    message: str
    uavs: tuple[str, ...] = ()
    node: str | None = None
    time_s: float | None = None

    def to_json(self) -> dict:
        """A JSON-ready dict."""
        return {"rule": self.rule, "message": self.message, "uavs": list(self.uavs),
                "node": self.node, "time_s": self.time_s}


@dataclass(frozen=True)
class ValidationReport:
    """The verdict: valid when there is no violation."""

    violations: tuple[Violation, ...]
    checked: dict

    @property
    def valid(self) -> bool:
        """True when no rule is broken."""
        return not self.violations

    def to_json(self) -> dict:
        """``{"valid", "count", "violations", "checked"}``."""
        return {"valid": self.valid, "count": len(self.violations),
                "violations": [v.to_json() for v in self.violations], "checked": self.checked}


def _flying_intervals(uav) -> list[tuple[float, float]]:
    """When the drone is airborne or hovering at tasks: departures to station landings."""
    out = []
    start = None
    for v in uav.visits:
        if v.kind == "station":
            if start is not None:
                out.append((start, v.arrive_s))
            start = v.depart_s
    return out


def validate(scenario, schedule, dt_s: float = 0.1, step_m: float = 0.5) -> ValidationReport:
    """Check ``schedule`` (a :class:`mctp.plans.schedule.Schedule`) against ``scenario``.

    Raises
    ------
    InputError
        When ``dt_s`` or ``step_m`` is not a finite number > 0.
    """
    for name, value in (("dt_s", dt_s), ("step_m", step_m)):
        if not (isinstance(value, Real) and math.isfinite(value) and value > 0):
            raise InputError(f"validate: {name} must be a finite number > 0, got {value!r}")
    with np.errstate(all="ignore"):  # absurd numbers overflow; they are reported instead
        return _validate(scenario, schedule, float(dt_s), float(step_m))


def _validate(scenario, schedule, dt_s: float, step_m: float) -> ValidationReport:
    found: list[Violation] = []
    add = found.append
    tasks = {t.id: t for t in scenario.tasks}
    stations = {s.id: s for s in scenario.stations}
    uav = scenario.uav
    served: dict[str, list[str]] = {}
    starts, ends = [], []
    station_use: dict[str, list[tuple[float, float, str]]] = {}
    total_hold = 0.0
    for u in schedule.uavs:
        visits = u.visits
        first, last = visits[0], visits[-1]
        for end_visit, label in ((first, "start"), (last, "end")):
            if end_visit.kind != "station" or end_visit.node not in stations:
                add(Violation("stations", f"{u.id}: {label} '{end_visit.node}' is not a station",
                              (u.id,), end_visit.node))
        starts.append(first.node)
        ends.append(last.node)
        if last.depart_s is not None:
            add(Violation("times", f"{u.id}: the end visit must have depart_s null", (u.id,),
                          last.node))
        prev_depart = None
        sortie_start = None
        for k, v in enumerate(visits):
            where = f"{u.id}: visits[{k}] '{v.node}'"
            total_hold += v.hold_s
            if v.hold_s < -TIME_TOL_S:
                add(Violation("times", f"{where}: hold_s is negative ({v.hold_s:g})", (u.id,),
                              v.node, v.arrive_s))
            if v.work_s < -TIME_TOL_S:
                add(Violation("times", f"{where}: work_s is negative ({v.work_s:g})", (u.id,),
                              v.node, v.arrive_s))
            if v.depart_s is None and k < len(visits) - 1:
                add(Violation("times", f"{where}: depart_s is null before the end visit",
                              (u.id,), v.node, v.arrive_s))
            if v.depart_s is not None and abs(v.depart_s - (v.arrive_s + v.work_s + v.hold_s)) \
                    > TIME_TOL_S:
                add(Violation("times", f"{where}: depart_s {v.depart_s:.3f} != arrive + work + "
                                       f"hold = {v.arrive_s + v.work_s + v.hold_s:.3f}",
                              (u.id,), v.node, v.arrive_s))
            if prev_depart is not None and v.arrive_s < prev_depart - TIME_TOL_S:
                add(Violation("times", f"{where}: arrives at {v.arrive_s:.3f} s before leaving "
                                       f"the previous node at {prev_depart:.3f} s", (u.id,),
                              v.node, v.arrive_s))
            if v.kind == "task":
                if v.node not in tasks:
                    add(Violation("tasks", f"{where}: unknown task", (u.id,), v.node))
                else:
                    served.setdefault(v.node, []).append(u.id)
                    if abs(v.work_s - tasks[v.node].work_s) > TIME_TOL_S:
                        add(Violation("tasks", f"{where}: work_s {v.work_s:g} differs from the "
                                               f"task's {tasks[v.node].work_s:g}", (u.id,),
                                      v.node, v.arrive_s))
            elif v.node in stations:
                leave = np.inf if v.depart_s is None else v.depart_s
                station_use.setdefault(v.node, []).append((v.arrive_s, leave, u.id))
                if 0 < k < len(visits) - 1 and v.work_s < uav.swap_s - TIME_TOL_S:
                    add(Violation("recharge", f"{where}: recharge stop of {v.work_s:g} s, under "
                                              f"swap_s = {uav.swap_s:g} s", (u.id,), v.node,
                                  v.arrive_s))
                if sortie_start is not None and k > 0:
                    length = v.arrive_s - sortie_start
                    if length > uav.endurance_s + TIME_TOL_S:
                        add(Violation("endurance", f"{where}: sortie of {length:.1f} s, over "
                                                   f"endurance_s = {uav.endurance_s:g} s",
                                      (u.id,), v.node, v.arrive_s))
                sortie_start = v.depart_s
            elif 0 < k < len(visits) - 1:  # the ends are checked above
                add(Violation("stations", f"{where}: '{v.node}' is not a station", (u.id,),
                              v.node, v.arrive_s))
            # the trajectory is at the node while the drone is there
            point = (tasks.get(v.node) or stations.get(v.node))
            if point is not None:
                stay_end = v.arrive_s if v.depart_s is None else v.depart_s
                ts = np.linspace(v.arrive_s, stay_end, 5)
                off = np.linalg.norm(u.trajectory.position_at(ts) - np.array(point.xyz), axis=1)
                if off.max() > 0.5:
                    add(Violation("trajectory", f"{where}: the trajectory is {off.max():.2f} m "
                                                f"from the node while the drone is there",
                                  (u.id,), v.node, float(ts[np.argmax(off)])))
            prev_depart = v.depart_s
        _check_path(scenario, u, step_m, add)
    # tasks once
    for tid in tasks:
        count = len(served.get(tid, []))
        if count != 1:
            add(Violation("tasks", f"task '{tid}' is served {count} times, not once",
                          tuple(served.get(tid, [])), tid))
    # stations: distinct starts and ends; idle drones hold their stations
    for label, ids in (("start", starts), ("end", ends)):
        for sid in {s for s in ids if ids.count(s) > 1}:
            add(Violation("stations", f"two drones share the {label} station '{sid}'", (), sid))
    buffer_s = float(scenario.conflicts.time_buffer_s)
    idle = set(stations) - set(starts)
    for sid in idle:
        station_use.setdefault(sid, []).append((0.0, np.inf, "(parked)"))
    for sid, uses in station_use.items():
        uses.sort()
        for (_, a1, ua), (b0, _, ub) in zip(uses[:-1], uses[1:], strict=True):
            if b0 < a1 - TIME_TOL_S and ua != ub:
                add(Violation("stations", f"station '{sid}' holds {ua} and {ub} at once from "
                                          f"{b0:.1f} s", tuple(u for u in (ua, ub)
                                                               if u != "(parked)"), sid, b0))
            elif b0 < a1 + buffer_s - TIME_TOL_S and ua != ub:
                add(Violation("buffer", f"station '{sid}': {ub} arrives {b0 - a1:.1f} s after "
                                        f"{ua} leaves, within the {buffer_s:g} s buffer",
                              tuple(u for u in (ua, ub) if u != "(parked)"), sid, b0))
    _check_separation(scenario, schedule, dt_s, add)
    if buffer_s > 0:
        _check_buffer(scenario, schedule, dt_s, add)
    _check_objective(schedule, total_hold, add)
    checked = {"uavs": len(schedule.uavs), "tasks": len(tasks), "dt_s": dt_s,
               "step_m": step_m}
    return ValidationReport(tuple(found), checked)


def _check_path(scenario, u, step_m: float, add) -> None:
    """Speeds between samples, and points along the path outside every building."""
    t, xyz = u.trajectory.t_s, u.trajectory.xyz_m
    lim = scenario.uav
    dt = np.diff(t)
    d = np.diff(xyz, axis=0)
    vh = np.hypot(d[:, 0], d[:, 1]) / dt
    vz = d[:, 2] / dt
    fast = (vh > lim.v_horizontal * (1 + SPEED_TOL)) | (vz > lim.v_up * (1 + SPEED_TOL)) | (
        vz < -lim.v_down * (1 + SPEED_TOL))
    for k in np.flatnonzero(fast)[:3]:
        add(Violation("speed", f"{u.id}: between {t[k]:.2f} s and {t[k + 1]:.2f} s it flies "
                               f"{vh[k]:.2f} m/s horizontally and {vz[k]:.2f} m/s vertically",
                      (u.id,), None, float(t[k])))
    _check_thrust(u, lim, t, xyz, add)
    # points every step_m along the path
    length = np.linalg.norm(d, axis=1)
    total = float(np.sum(np.ceil(length / step_m)))
    if not math.isfinite(total) or total > MAX_PATH_SAMPLES:
        add(Violation("trajectory", f"{u.id}: the path is {float(length.sum()):.3g} m long, too "
                                    f"long to check every {step_m:g} m; only its samples are "
                                    "checked against the buildings", (u.id,)))
        pts, times = xyz, t
    elif len(d):
        counts = np.maximum(1, np.ceil(length / step_m).astype(int))
        frac = np.concatenate([np.arange(c) / c for c in counts])
        seg = np.repeat(np.arange(len(d)), counts)
        pts = np.vstack([xyz[seg] + frac[:, None] * d[seg], xyz[-1:]])
        times = np.concatenate([t[seg] + frac * dt[seg], t[-1:]])
    else:  # a single sample
        pts, times = xyz, t
    city = scenario.city
    polys = np.array(city.footprints, dtype=object)
    tree = shapely.STRtree(polys)
    ip, ib = tree.query(shapely.points(pts[:, :2]), predicate="within")
    inside = np.flatnonzero(pts[ip, 2] < city.heights_m[ib])
    # one violation per building entered, at the first sample inside it
    order = inside[np.argsort(times[ip[inside]], kind="stable")]
    _, first = np.unique(ib[order], return_index=True)
    for k in order[np.sort(first)]:
        p = ip[k]
        add(Violation("buildings", f"{u.id}: at {times[p]:.2f} s the trajectory is inside "
                                   f"building '{city.ids[ib[k]]}' at "
                                   f"{np.round(pts[p], 2).tolist()}", (u.id,), None,
                      float(times[p])))


def _check_thrust(u, lim, t, xyz, add) -> None:
    """The thrust the samples ask for, ``m |a + g e_z|``, within the UAV's thrust range.

    Velocities are the chords between samples and accelerations their differences over
    the chords' mid-times; a repeated sample time (a stop) is dropped first. The
    trajectories' samples include the profile's switching points, so the finite
    differences meet the limits to rounding (``SPEED_TOL`` is the slack).
    """
    keep = np.concatenate([[True], np.diff(t) > 1e-6])
    t, xyz = t[keep], xyz[keep]
    if len(t) < 3:
        return
    v = np.diff(xyz, axis=0) / np.diff(t)[:, None]
    mid = (t[:-1] + t[1:]) / 2
    a = np.diff(v, axis=0) / np.diff(mid)[:, None]
    a[:, 2] += GRAVITY
    thrust = lim.mass_kg * np.linalg.norm(a, axis=1)
    bad = (thrust > lim.thrust_max_n * (1 + SPEED_TOL)) | (
        thrust < lim.thrust_min_n * (1 - SPEED_TOL))
    for k in np.flatnonzero(bad)[:3]:
        add(Violation("thrust", f"{u.id}: around {t[k + 1]:.2f} s it needs {thrust[k]:.2f} N "
                                f"of thrust, outside [{lim.thrust_min_n:g}, "
                                f"{lim.thrust_max_n:g}] N", (u.id,), None, float(t[k + 1])))


def _check_separation(scenario, schedule, dt_s: float, add) -> None:
    """Pairwise separation at common sample times while both drones are airborne.

    The samples are the multiples of ``dt_s`` from 0 to the last landing, taken in blocks
    of :data:`SEPARATION_CHUNK` so that memory stays bounded on long plans.
    """
    rules = scenario.conflicts
    uavs = list(schedule.uavs)
    if len(uavs) < 2:
        return
    flying = [_flying_intervals(u) for u in uavs]
    ends = [b for iv in flying for _, b in iv]
    if not ends:
        return
    start = max(0.0, min(a for iv in flying for a, _ in iv)) / dt_s
    stop = max(0.0, max(ends)) / dt_s
    if not math.isfinite(stop) or stop - start > MAX_SEPARATION_STEPS:
        add(Violation("times", f"the drones fly until {max(ends):.6g} s: too long to check the "
                               f"separation every {dt_s:g} s"))
        return
    first, last = int(math.floor(start)), int(math.ceil(stop)) + 1
    found: dict[tuple[int, int], list] = {}  # pair -> [first time, worst distance, its time]
    for lo in range(first, last, SEPARATION_CHUNK):
        times = np.arange(lo, min(lo + SEPARATION_CHUNK, last)) * dt_s
        active = np.zeros((len(uavs), len(times)), dtype=bool)
        for i, iv in enumerate(flying):
            for a, b in iv:
                active[i] |= (times > a + TIME_TOL_S) & (times < b - TIME_TOL_S)
        busy = [i for i in range(len(uavs)) if active[i].any()]
        pos = {i: uavs[i].trajectory.position_at(times) for i in busy}
        for x, i in enumerate(busy):
            for j in busy[x + 1:]:
                both = active[i] & active[j]
                if not both.any():
                    continue
                d = pos[i][both] - pos[j][both]
                close = within(d, rules)
                if not close.any():
                    continue
                k = np.flatnonzero(close)
                ts = times[both][k]
                dist = np.linalg.norm(d[k], axis=1)
                worst = int(np.argmin(dist))
                seen = found.setdefault((i, j), [float(ts[0]), np.inf, 0.0])
                if dist[worst] < seen[1]:
                    seen[1], seen[2] = float(dist[worst]), float(ts[worst])
    for (i, j), (t_first, dist, t_worst) in sorted(found.items()):
        add(Violation("separation", f"{uavs[i].id} and {uavs[j].id} are {dist:.2f} m apart at "
                                    f"{t_worst:.1f} s (within {rules.separation_m:g} m "
                                    f"from {t_first:.1f} s)", (uavs[i].id, uavs[j].id), None,
                      t_worst))


#: Samples per time window of the buffer check's broad phase.
BUFFER_WINDOW = 50


def _check_buffer(scenario, schedule, dt_s: float, add) -> None:
    """Separation under every relative shift of two timelines within the buffer.

    Every drone is sampled every ``dt_s`` while airborne; for each pair, sample ``t`` of
    one drone is compared with samples ``t + k dt_s`` (``|k dt_s| <= B``) of the other.
    The samples are cut into windows of :data:`BUFFER_WINDOW`; only window pairs whose
    boxes come within the separation and whose times within ``B`` are compared.
    """
    rules = scenario.conflicts
    buffer_s = float(rules.time_buffer_s)
    uavs = list(schedule.uavs)
    flying = [_flying_intervals(u) for u in uavs]
    ends = [b for iv in flying for _, b in iv]
    if len(uavs) < 2 or not ends:
        return
    stop = max(ends)
    if not math.isfinite(stop) or stop / dt_s > MAX_SEPARATION_STEPS:
        return  # reported by the separation check
    times = np.arange(0, int(math.ceil(stop / dt_s)) + 1) * dt_s
    lag = int(math.floor(buffer_s / dt_s + 1e-9))
    w = BUFFER_WINDOW
    n_win = -(-len(times) // w)
    reach = -(-lag // w) + 1
    margin = np.array([rules.separation_m] * 2 + [
        rules.vertical_separation_m if rules.shape == "cylinder" else rules.separation_m])
    pos, active, lo, hi = [], [], [], []
    for u, iv in zip(uavs, flying, strict=True):
        on = np.zeros(len(times), dtype=bool)
        for a, b in iv:
            on |= (times > a + TIME_TOL_S) & (times < b - TIME_TOL_S)
        p = u.trajectory.position_at(times)
        padded = np.where(on[:, None], p, np.nan)
        padded = np.vstack([padded, np.full((n_win * w - len(times), 3), np.nan)])
        blocks = padded.reshape(n_win, w, 3)
        with warnings.catch_warnings():  # idle windows are all NaN: boxes that meet nothing
            warnings.simplefilter("ignore", RuntimeWarning)
            lo.append(np.nanmin(blocks, axis=1))
            hi.append(np.nanmax(blocks, axis=1))
        pos.append(padded)
        active.append(np.r_[on, np.zeros(n_win * w - len(times), dtype=bool)])
    index = np.arange(w)
    for i in range(len(uavs)):
        for j in range(i + 1, len(uavs)):
            worst = None  # (distance, |shift|, t, shift)
            for step in range(-reach, reach + 1):
                wa = np.arange(max(0, -step), min(n_win, n_win - step))
                wb = wa + step
                near = ((lo[i][wa] <= hi[j][wb] + margin) & (lo[j][wb] <= hi[i][wa] + margin)
                        ).all(axis=1)  # NaN boxes (idle windows) compare False
                for a, b in zip(wa[near].tolist(), wb[near].tolist(), strict=True):
                    ra, rb = a * w + index, b * w + index
                    shift = rb[None, :] - ra[:, None]
                    ok = (np.abs(shift) <= lag) & active[i][ra][:, None] & active[j][rb][None, :]
                    if not ok.any():
                        continue
                    d = pos[i][ra][:, None, :] - pos[j][rb][None, :, :]
                    close = ok & within(d, rules)
                    if not close.any():
                        continue
                    k = np.flatnonzero(close.ravel())
                    dist = np.linalg.norm(d.reshape(-1, 3)[k], axis=1)
                    best = int(np.argmin(dist))
                    ka, kb = divmod(int(k[best]), w)
                    cand = (float(dist[best]), float(times[ra[ka]]),
                            float((rb[kb] - ra[ka]) * dt_s))
                    if worst is None or cand[0] < worst[0]:
                        worst = cand
            if worst is not None:
                dist, t, shift = worst
                add(Violation("buffer", f"{uavs[i].id} and {uavs[j].id} come {dist:.2f} m "
                                        f"apart (within {rules.separation_m:g} m) when "
                                        f"{uavs[j].id}'s timeline is {-shift:+.1f} s off, within "
                                        f"the {buffer_s:g} s buffer (at {t:.1f} s)",
                              (uavs[i].id, uavs[j].id), None, t))


def _check_objective(schedule, total_hold: float, add) -> None:
    """The reported objective block against the plan's own sums."""
    obj = schedule.objective or {}
    if not isinstance(obj, Mapping):
        add(Violation("objective", f"objective must be an object, got {type(obj).__name__}"))
        return
    own = {"f1_uavs": float(len(schedule.uavs)),
           "f2_distance_m": float(sum(u.trajectory.length_m for u in schedule.uavs)),
           "f3_makespan_s": float(max((u.end_s for u in schedule.uavs), default=0.0)),
           "f4_hold_s": float(total_hold)}
    for key, value in own.items():
        if key not in obj:
            add(Violation("objective", f"objective.{key} is missing"))
            continue
        raw = obj[key]
        try:
            ok = isinstance(raw, Real) and not isinstance(raw, bool)
            reported = float(raw) if ok else math.nan
        except OverflowError:  # an integer too large for a float
            reported = math.nan
        if not math.isfinite(reported):
            add(Violation("objective", f"objective.{key} is not a finite number: "
                                       f"{str(raw)[:40]}"))
            continue
        if abs(reported - value) > max(1e-3, 1e-4 * abs(value)):
            add(Violation("objective", f"objective.{key} is {reported:g} but the plan adds up "
                                       f"to {value:g}"))
