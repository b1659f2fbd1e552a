"""QGroundControl export: one ``.plan`` file per drone (PX4 multicopter missions).

Each mission is: ``MAV_CMD_NAV_TAKEOFF`` (22) at the drone's start station, then
``MAV_CMD_NAV_WAYPOINT`` (16) items at the corners of its trajectory (the samples that
a 3D Douglas-Peucker simplification to :data:`CORNER_TOLERANCE_M` keeps) and at every
visit, with the time the drone stays there (work plus hold at a task, the battery swap
plus hold at a recharge station, the hold before it sets off at its start station) as
the waypoint's hold (param1), and ``MAV_CMD_NAV_LAND`` (21) at its end station. All
altitudes are in the relative frame (``MAV_FRAME_GLOBAL_RELATIVE_ALT``, 3): metres above
the planned home position, which sits on the ground below the start station (its altitude
is the georeference's ``ground_m``). QGroundControl's plan format: version 1, fileType
"Plan", mission version 2.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mctp.export.geoplan import GeoPlan, GeoTrack

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
FIRMWARE_PX4 = 12
VEHICLE_QUADROTOR = 2

#: How far (m) the waypoint path may deviate from the trajectory between visits.
CORNER_TOLERANCE_M = 0.5


def douglas_peucker(xyz: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Indices of the points of a 3D polyline that keep it within ``tolerance_m``."""
    n = len(xyz)
    if n <= 2:
        return np.arange(n)
    keep = np.zeros(n, dtype=bool)
    keep[[0, n - 1]] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        a, b = xyz[i], xyz[j]
        seg = b - a
        pts = xyz[i + 1:j] - a
        length2 = float(seg @ seg)
        if length2 > 0:
            s = np.clip(pts @ seg / length2, 0.0, 1.0)
            d = np.linalg.norm(pts - s[:, None] * seg, axis=1)
        else:
            d = np.linalg.norm(pts, axis=1)
        k = int(np.argmax(d))
        if d[k] > tolerance_m:
            m = i + 1 + k
            keep[m] = True
            stack += [(i, m), (m, j)]
    return np.flatnonzero(keep)


def _item(seq: int, command: int, llh, hold_s: float = 0.0) -> dict:
    lon, lat, h = (float(v) for v in llh)
    params = [round(hold_s, 6), 0, 0, None, round(lat, 9), round(lon, 9), round(h, 3)]
    if command == MAV_CMD_NAV_TAKEOFF:
        params[0] = 0
    return {"AMSLAltAboveTerrain": None, "Altitude": round(h, 3), "AltitudeMode": 1,
            "autoContinue": True, "command": command, "doJumpId": seq,
            "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT, "params": params, "type": "SimpleItem"}


def mission_items(plan: GeoPlan, track: GeoTrack) -> list[dict]:
    """The mission items of one drone (take-off, waypoints, land)."""
    visits = track.visits
    first = plan.point(visits[0].node)
    items = [_item(1, MAV_CMD_NAV_TAKEOFF, first.llh)]
    if visits[0].hold_s > 0:
        items.append(_item(len(items) + 1, MAV_CMD_NAV_WAYPOINT, first.llh, visits[0].hold_s))
    for prev, visit in zip(visits[:-1], visits[1:], strict=True):
        lo = np.searchsorted(track.t_s, prev.depart_s, side="left")
        hi = np.searchsorted(track.t_s, visit.arrive_s, side="right")
        leg = slice(lo, hi)
        for k in douglas_peucker(track.xyz[leg], CORNER_TOLERANCE_M)[1:-1]:
            items.append(_item(len(items) + 1, MAV_CMD_NAV_WAYPOINT, track.llh[lo + k]))
        point = plan.point(visit.node)
        if visit.depart_s is None:
            items.append(_item(len(items) + 1, MAV_CMD_NAV_LAND, point.llh))
        else:
            items.append(_item(len(items) + 1, MAV_CMD_NAV_WAYPOINT, point.llh,
                               visit.depart_s - visit.arrive_s))
    return items


def plan_qgc(plan: GeoPlan, track: GeoTrack) -> dict:
    """One drone's QGroundControl ``.plan`` document."""
    lon, lat, _ = (float(v) for v in plan.point(track.visits[0].node).llh)
    return {
        "fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "version": 2, "firmwareType": FIRMWARE_PX4, "vehicleType": VEHICLE_QUADROTOR,
            "cruiseSpeed": plan.cruise_speed, "hoverSpeed": plan.cruise_speed,
            "globalPlanAltitudeMode": 1,
            "plannedHomePosition": [round(lat, 9), round(lon, 9), plan.georef.ground_m],
            "items": mission_items(plan, track)},
    }


def write_qgc(plan: GeoPlan, path: Path) -> list[Path]:
    """Write ``path/<drone id>.plan`` for every drone; return the paths written."""
    path.mkdir(parents=True, exist_ok=True)
    out = []
    for track in plan.tracks:
        target = path / f"{track.id}.plan"
        target.write_text(json.dumps(plan_qgc(plan, track), indent=1), encoding="utf-8")
        out.append(target)
    return out
