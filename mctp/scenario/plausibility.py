"""Plausibility checks of a scenario, run when it loads and before any geometry is built.

A value that cannot be right is an error (:class:`mctp.errors.InputError`); a value that
is unusual but may be right is a warning (:class:`mctp.errors.InputWarning`: one line on
stderr from the command line, an error with ``--strict``). Every message names the file
and the entity as written in it (``scenario.toml: tasks[0] (id 'i1'): ...``).

The rules (docs/files.md, "Plausibility checks", lists them with their reasons):

- **Degrees in a metric city.** City coordinates are metres. Longitude/latitude degrees
  given by mistake land in the *degree box* ``|x| <= 180, |y| <= 90``, a corner of a city
  whose origin is its south-west corner. The check applies when that box covers at most
  :data:`DEGREE_BOX_MAX_SHARE` of the city's bounds (a city of about 1 km or more).
  Every station and task in the box, at least half of them written with at least
  :data:`DEGREE_DECIMALS` decimals in x and y: an error. One in the box with both x and
  y written with at least :data:`DEGREE_DECIMALS` decimals (degrees are given to 1e-4
  degree, about 11 m, or finer; metres are rarely given to 0.1 mm): a warning.
- **Stations.** ``xyz`` is the hover point above the pad: at most
  :data:`STATION_HOVER_MAX_M` above a roof (within ``margin_m`` of the footprint) or above
  open ground; anything else (a station hovering over a street far up) is a warning.
- **Heights.** Control points reach up to the tallest roof plus ``margin_m +
  corner_offset_m``; a terminal links only to points within ``radius_m``. A station or
  task more than ``radius_m`` above that (directly or through other terminals) has no
  link, so no route reaches it: an error. One more than :data:`HEIGHT_ABOVE_ROOFS_M` above
  the tallest roof: a warning.
- **The drone.** A multirotor's horizontal force is at most ``sqrt(T_max^2 - (m g)^2)``;
  against air drag ``rho Cd A v^2 / 2`` with a drag area no smaller than
  :data:`MIN_DRAG_AREA_M2` per kg^(2/3) that bounds its top speed, so a faster
  ``v_horizontal`` is an error (54 m/s for a 1 kg, 16 N drone: 54 km/h is 15 m/s); the
  climb (``T_max - m g``) and the descent (``m g - T_min``) likewise. Above consumer
  multirotors' figures (:data:`TOP_SPEED_M_S`, :data:`CLIMB_SPEED_M_S`,
  :data:`DESCENT_SPEED_M_S`) or below :data:`SLOWEST_SPEED_M_S`: a warning. Thrust over
  weight above :data:`MAX_THRUST_TO_WEIGHT`: an error; above
  :data:`HIGH_THRUST_TO_WEIGHT`: a warning; a mass above :data:`MAX_MASS_KG`: an error,
  above :data:`HEAVY_MASS_KG`: a warning; an endurance above :data:`LONG_ENDURANCE_S`: a
  warning.
- **Endurance.** No path is faster than the straight line at the speed limits (the time
  ``max(d_xy / v_h, climb / v_up, descent / v_down)``), so a task whose nearest station
  and back, so timed, plus its work exceed ``endurance_s`` cannot be served: an error.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from mctp.errors import InputError, InputWarning

#: Air density (kg/m^3), the International Standard Atmosphere at sea level.
AIR_DENSITY = 1.225
#: Gravity (m/s^2), as the rest of mctp uses it.
GRAVITY = 9.81
#: Smallest drag area Cd*A (m^2) of a 1 kg multirotor; it scales with mass^(2/3). A
#: generous bound: a Phantom-class airframe presents about 0.03-0.05 m^2 to the air.
MIN_DRAG_AREA_M2 = 0.01
#: Above these a speed is unusual. DJI's specifications: Phantom 2 15 m/s (the paper's
#: Table 3), Phantom 4 Pro 20 m/s (72 km/h), Mavic 3 21 m/s, Inspire 2 26 m/s (94 km/h);
#: climbs of 5-8 m/s and descents of 3-9 m/s.
TOP_SPEED_M_S = 30.0
CLIMB_SPEED_M_S = 12.0
DESCENT_SPEED_M_S = 10.0
#: Below this a speed is unusual (a slow walk).
SLOWEST_SPEED_M_S = 1.0
#: Thrust over weight: consumer multirotors about 2, racing quadcopters up to about 10-15.
HIGH_THRUST_TO_WEIGHT = 10.0
MAX_THRUST_TO_WEIGHT = 30.0
#: Mass (kg): the EU's open category ends at 25 kg; no multirotor weighs a tonne.
HEAVY_MASS_KG = 25.0
MAX_MASS_KG = 1000.0
#: Battery multirotors fly 20-45 min on a charge (Phantom 4 Pro 30 min, Mavic 3 46 min).
LONG_ENDURANCE_S = 7200.0
#: Highest hover point of a station above its roof or the ground (m).
STATION_HOVER_MAX_M = 30.0
#: A terminal this far above the tallest roof is unusual: the 120 m ceiling of the EU's
#: open category and the FAA's Part 107, counted above the tallest building.
HEIGHT_ABOVE_ROOFS_M = 120.0
#: The degree box may cover at most this share of the city for the degree check to apply.
DEGREE_BOX_MAX_SHARE = 0.05
#: Decimals of both x and y that make a point in the degree box look like degrees.
DEGREE_DECIMALS = 4


@dataclass(frozen=True)
class Finding:
    """One plausibility finding: ``level`` is ``"error"`` or ``"warning"``."""

    level: str
    message: str


def _terminals(scenario):
    for kind, items in (("stations", scenario.stations), ("tasks", scenario.tasks)):
        for k, item in enumerate(items):
            yield f"{scenario.source}: {kind}[{k}] (id '{item.id}')", kind, item


def _decimals(value: float) -> int:
    text = repr(float(value))
    if "e" in text or "." not in text:
        return 0
    return len(text.split(".")[1].rstrip("0"))


def in_degree_box(x: float, y: float) -> bool:
    """True when ``(x, y)`` could be a longitude/latitude pair (``|x| <= 180, |y| <= 90``)."""
    return abs(x) <= 180.0 and abs(y) <= 90.0


def _degree_box_share(bounds) -> float:
    x0, y0, x1, y1 = bounds
    w = max(0.0, min(x1, 180.0) - max(x0, -180.0))
    h = max(0.0, min(y1, 90.0) - max(y0, -90.0))
    return w * h / ((x1 - x0) * (y1 - y0))


def check_degrees(scenario) -> list[Finding]:
    """Stations and tasks given in degrees in a metric city (see the module's rules)."""
    bounds = scenario.city.bounds
    share = _degree_box_share(bounds)
    if share > DEGREE_BOX_MAX_SHARE:
        return []
    items = list(_terminals(scenario))
    inside = [(where, item) for where, _, item in items if in_degree_box(*item.xyz[:2])]
    x0, y0, x1, y1 = bounds
    city = f"the city's coordinates are metres (bounds [{x0:g}, {y0:g}, {x1:g}, {y1:g}])"
    degree_like = [item for _, item in inside
                   if min(_decimals(item.xyz[0]), _decimals(item.xyz[1])) >= DEGREE_DECIMALS]
    if len(items) >= 2 and len(inside) == len(items) and 2 * len(degree_like) >= len(items):
        return [Finding("error", f"{scenario.source}: every station and task lies within "
                                 f"|x| <= 180, |y| <= 90, which covers {share:.1%} of the "
                                 f"city: they look like longitude/latitude degrees, but {city}"
                                 f"; give xyz in the city's metres")]
    out = []
    for where, item in inside:
        x, y = item.xyz[:2]
        within = x0 <= x <= x1 and y0 <= y <= y1  # outside: an error of its own, later
        if within and min(_decimals(x), _decimals(y)) >= DEGREE_DECIMALS:
            out.append(Finding("warning", f"{where}: xyz {list(item.xyz)} looks like "
                                          f"longitude/latitude degrees ({len(inside)} of "
                                          f"{len(items)} stations and tasks lie within "
                                          f"|x| <= 180, |y| <= 90), but {city}"))
    return out


def check_uav(scenario) -> list[Finding]:
    """Speeds, thrust, mass and endurance against what a multirotor of that mass can do."""
    uav = scenario.uav
    where = f"{scenario.source}: uav"
    out = []
    weight = uav.mass_kg * GRAVITY
    if uav.mass_kg > MAX_MASS_KG:
        out.append(Finding("error", f"{where}: mass_kg = {uav.mass_kg:g} is heavier than any "
                                    f"multirotor (at most {MAX_MASS_KG:g} kg; grams?)"))
    elif uav.mass_kg > HEAVY_MASS_KG:
        out.append(Finding("warning", f"{where}: mass_kg = {uav.mass_kg:g} is unusual for a "
                                      f"drone (above {HEAVY_MASS_KG:g} kg)"))
    ratio = uav.thrust_max_n / weight
    if ratio > MAX_THRUST_TO_WEIGHT:
        out.append(Finding("error", f"{where}: thrust_max_n = {uav.thrust_max_n:g} N is "
                                    f"{ratio:.0f} times the weight {weight:.3g} N of "
                                    f"mass_kg = {uav.mass_kg:g}; no multirotor exceeds "
                                    f"{MAX_THRUST_TO_WEIGHT:g} (is the mass in the wrong "
                                    f"unit?)"))
    elif ratio > HIGH_THRUST_TO_WEIGHT:
        out.append(Finding("warning", f"{where}: thrust_max_n = {uav.thrust_max_n:g} N is "
                                      f"{ratio:.0f} times the weight, unusual (consumer "
                                      f"multirotors: about 2)"))
    drag_area = MIN_DRAG_AREA_M2 * uav.mass_kg ** (2.0 / 3.0)

    def top_speed(force_n: float) -> float:
        return math.sqrt(2.0 * max(force_n, 0.0) / (AIR_DENSITY * drag_area))

    thrust = f"thrust_max_n = {uav.thrust_max_n:g} N against the weight {weight:.3g} N"
    limits = (
        ("v_horizontal", math.sqrt(max(uav.thrust_max_n ** 2 - weight ** 2, 0.0)),
         f"the most horizontal force ({thrust})", TOP_SPEED_M_S),
        ("v_up", uav.thrust_max_n - weight, f"the most climbing force ({thrust})",
         CLIMB_SPEED_M_S),
        ("v_down", weight - uav.thrust_min_n,
         f"the most descending force (the weight {weight:.3g} N against thrust_min_n = "
         f"{uav.thrust_min_n:g} N)", DESCENT_SPEED_M_S),
    )
    for name, force, what, usual in limits:
        value = getattr(uav, name)
        bound = top_speed(force)
        kmh = (f" ({value:g} km/h is {value / 3.6:.3g} m/s)"
               if value / 3.6 <= min(bound, usual) else "")
        if value > bound:
            out.append(Finding("error", f"{where}: {name} = {value:g} m/s is more than a "
                                        f"multirotor of {uav.mass_kg:g} kg can fly: "
                                        f"{what}, {force:.3g} N, balances the drag of even a "
                                        f"small drag area ({drag_area:.3g} m2) at "
                                        f"{bound:.3g} m/s{kmh}"))
        elif value > usual:
            out.append(Finding("warning", f"{where}: {name} = {value:g} m/s is above "
                                          f"consumer multirotors' {usual:g} m/s{kmh}"))
        elif value < SLOWEST_SPEED_M_S:
            out.append(Finding("warning", f"{where}: {name} = {value:g} m/s is unusually "
                                          f"slow (below {SLOWEST_SPEED_M_S:g} m/s)"))
    if uav.endurance_s > LONG_ENDURANCE_S:
        out.append(Finding("warning", f"{where}: endurance_s = {uav.endurance_s:g} s "
                                      f"({uav.endurance_s / 3600:.3g} h) is long for a "
                                      f"battery multirotor (20-45 min; seconds?)"))
    return out


def flight_ceiling_m(scenario) -> float:
    """The highest control point: the tallest roof plus ``margin_m + corner_offset_m``."""
    s = scenario.network
    return max(float(np.max(scenario.city.heights_m)) + s.margin_m + s.corner_offset_m,
               s.min_altitude_m)


def check_heights(scenario) -> list[Finding]:
    """Terminals no link can reach (too far above every control point) or far above roofs."""
    items = list(_terminals(scenario))
    z = np.array([item.xyz[2] for _, _, item in items])
    ceiling = flight_ceiling_m(scenario)
    radius = scenario.network.radius_m
    # a terminal links only within radius_m; climb from the ceiling through terminals
    reach = ceiling
    for h in np.sort(z[z > ceiling]):
        if h - reach > radius:
            break
        reach = h
    tallest = float(np.max(scenario.city.heights_m))
    out = []
    for (where, _, _), h in zip(items, z, strict=True):
        if h > reach:
            out.append(Finding("error", f"{where}: z = {h:g} m is {h - ceiling:.0f} m above "
                                        f"the highest flight layer ({ceiling:g} m: the "
                                        f"tallest roof plus the margin), farther than "
                                        f"radius_m = {radius:g} m, so no route can reach it "
                                        f"(a height in the wrong unit?)"))
        elif h > tallest + HEIGHT_ABOVE_ROOFS_M:
            out.append(Finding("warning", f"{where}: z = {h:g} m is {h - tallest:.0f} m above "
                                          f"the tallest roof ({tallest:g} m), unusually high"))
    return out


def check_stations(scenario) -> list[Finding]:
    """Stations that are neither above a roof nor on open ground."""
    import shapely

    margin = scenario.network.margin_m
    polys, _, tree = scenario.city.inflated(margin)
    heights = np.asarray(scenario.city.heights_m)
    out = []
    for k, station in enumerate(scenario.stations):
        where = f"{scenario.source}: stations[{k}] (id '{station.id}')"
        x, y, z = station.xyz
        point = shapely.Point(x, y)
        under = [int(j) for j in tree.query(point) if polys[int(j)].contains(point)]
        roofs = heights[under] if under else np.zeros(0)
        below = roofs[roofs <= z + 1e-9]
        ground = 0.0 if len(below) == 0 else float(below.max())
        if z - ground <= STATION_HOVER_MAX_M:
            continue
        near = int(shapely.distance(polys, point).argmin())
        what = (f"{z - ground:.0f} m above the roof of building '{scenario.city.ids[under[0]]}'"
                if len(below) else
                f"{z:.0f} m above open ground (the nearest roof, building "
                f"'{scenario.city.ids[near]}', is "
                f"{float(shapely.distance(polys[near], point)) + margin:.0f} m away)")
        out.append(Finding("warning", f"{where}: xyz {list(station.xyz)} hovers {what}; a "
                                      f"station is the hover point above its pad, at most "
                                      f"{STATION_HOVER_MAX_M:g} m above a roof or the ground"))
    return out


def straight_time_s(a: np.ndarray, b: np.ndarray, uav) -> np.ndarray:
    """A lower bound on the flight time from ``a`` to ``b`` (broadcast ``(..., 3)``)."""
    d = np.asarray(b, dtype=float) - np.asarray(a, dtype=float)
    dxy = np.hypot(d[..., 0], d[..., 1])
    return np.maximum.reduce([dxy / uav.v_horizontal, np.maximum(d[..., 2], 0) / uav.v_up,
                              np.maximum(-d[..., 2], 0) / uav.v_down])


def check_endurance(scenario) -> list[Finding]:
    """Tasks that no sortie can serve, by the straight-line bound on every flight."""
    uav = scenario.uav
    s = np.array([st.xyz for st in scenario.stations], dtype=float)
    t = np.array([tk.xyz for tk in scenario.tasks], dtype=float)
    out_t = straight_time_s(s[:, None, :], t[None, :, :], uav)
    back_t = straight_time_s(t[:, None, :], s[None, :, :], uav)
    need = out_t.min(axis=0) + back_t.min(axis=1) + np.array([tk.work_s for tk in scenario.tasks])
    out = []
    for k in np.flatnonzero(need > uav.endurance_s)[:1]:  # the first is enough
        task = scenario.tasks[k]
        near = float(np.linalg.norm(s - t[k], axis=1).min())
        out.append(Finding("error", f"{scenario.source}: tasks[{k}] (id '{task.id}'): no drone "
                                    f"can serve it within endurance_s = {uav.endurance_s:g} s, "
                                    f"even flying straight: the nearest station is "
                                    f"{near:.0f} m away, so out and back with work_s = "
                                    f"{task.work_s:g} s takes at least {need[k]:.1f} s"))
    return out


#: The checks, cheapest first; each takes a scenario and returns findings.
CHECKS = (check_uav, check_degrees, check_heights, check_stations, check_endurance)


def check_plausibility(scenario) -> list[Finding]:
    """Every finding of every check on ``scenario``, errors and warnings."""
    findings: list[Finding] = []
    for check in CHECKS:
        findings.extend(check(scenario))
    return findings


def enforce(scenario) -> None:
    """Raise the first error of :func:`check_plausibility`; warn about the rest.

    Raises
    ------
    InputError
        For the first finding that cannot be right.
    """
    findings = check_plausibility(scenario)
    for f in findings:
        if f.level == "error":
            raise InputError(f.message)
    for f in findings:
        warnings.warn(f.message, InputWarning, stacklevel=3)
