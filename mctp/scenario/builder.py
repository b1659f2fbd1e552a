"""Build a scenario from a city and task/station points (``mctp scenario build``).

Tasks and stations come as CSV or GeoJSON points:

- CSV with a header: ``id, lon, lat, height_m[, work_s]`` (WGS 84 degrees and metres above
  the ground; needs a georeferenced city) or ``id, x, y, z[, work_s]`` (local metres).
  ``id`` is optional (ids ``i1, i2, ...`` for tasks and ``s1, s2, ...`` for stations are
  generated), and so is ``work_s`` (the ``work_s`` default is used);
- a GeoJSON FeatureCollection of Points ``[lon, lat]`` or ``[lon, lat, height]`` with the
  properties ``id``, ``height_m`` (else the third coordinate) and ``work_s``.

Every point is checked: a value that does not parse, a point outside the city's bounds or
inside a building is one line naming the file, the row (1 = the first row after the
header; ``features[k]`` in GeoJSON) and the column. The inside-a-building test is one
vectorised STRtree query for all points (:meth:`mctp.geometry.city.buildings.City.points_clear`).

Without stations, ``K`` stations are chosen by p-median over the city's rooftop sites
(the paper's section 4.1.1), ``K`` = ``--p-median`` or one per five tasks.
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mctp.errors import InputError, closest_hint
from mctp.geometry.city.buildings import City
from mctp.scenario.definition import NetworkSettings, Scenario, Station, Task, UavModel, read_table

#: Default work time of a task without ``work_s`` (s).
DEFAULT_WORK_S = 30.0

#: Default number of tasks per p-median station when ``--p-median`` is not given.
TASKS_PER_STATION = 5

_LONLAT_COLUMNS = ("lon", "lat", "height_m")
_LOCAL_COLUMNS = ("x", "y", "z")


@dataclass(frozen=True)
class PointTable:
    """Points read from a file: ids (``None`` where not given), local xyz, work times.

    ``where[k]`` names the row of point ``k`` for messages (``"tasks.csv: row 3"``) and
    ``columns`` the columns (or properties) the position came from.
    """

    ids: tuple[str | None, ...]
    xyz: np.ndarray
    work_s: np.ndarray
    where: tuple[str, ...]
    columns: tuple[str, str, str]


def _number(text: str, where: str, column: str) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise InputError(f"{where}, column {column}: not a number: {text!r}") from None
    if not math.isfinite(value):
        raise InputError(f"{where}, column {column}: not a finite number: {text!r}")
    return value


def read_csv_points(path: Path, kind: str) -> tuple[list, list, list, list, tuple]:
    """Rows of a point CSV: ids, (a, b, c) coordinates, work times, row labels, columns."""
    source = path.name
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None
    reader = csv.reader(text.splitlines())
    header = [h.strip().lower() for h in next(reader, [])]
    if not header:
        raise InputError(f"{source}: empty file; expected a header such as "
                         f"'id,lon,lat,height_m,work_s'")
    if all(c in header for c in _LONLAT_COLUMNS):
        columns = _LONLAT_COLUMNS
    elif all(c in header for c in _LOCAL_COLUMNS):
        columns = _LOCAL_COLUMNS
    else:
        missing = [c for c in _LONLAT_COLUMNS if c not in header]
        hint = "".join(closest_hint(m, header) for m in missing[:1]) if missing else ""
        raise InputError(f"{source}: header must have columns lon, lat, height_m (degrees, "
                         f"metres above ground) or x, y, z (local metres); got "
                         f"{', '.join(header)}{hint}")
    known = {"id", "work_s", *columns}
    for name in header:
        if name not in known:
            raise InputError(f"{source}: unknown column '{name}'" + closest_hint(name, known))
    col = {name: header.index(name) for name in header}
    ids, coords, works, wheres = [], [], [], []
    for r, row in enumerate(reader, start=1):
        if not row or all(not cell.strip() for cell in row):
            continue
        where = f"{source}: row {r}"
        if len(row) != len(header):
            raise InputError(f"{where}: has {len(row)} values, the header {len(header)}")
        ident = row[col["id"]].strip() if "id" in col else ""
        ids.append(ident or None)
        coords.append(tuple(_number(row[col[c]], where, c) for c in columns))
        if "work_s" in col and row[col["work_s"]].strip():
            works.append(_number(row[col["work_s"]], where, "work_s"))
        else:
            works.append(None)
        wheres.append(where)
    if not coords:
        raise InputError(f"{source}: no {kind} (the file has a header and no rows)")
    return ids, coords, works, wheres, columns


def read_geojson_points(path: Path, kind: str) -> tuple[list, list, list, list, tuple]:
    """Points of a GeoJSON FeatureCollection, in the same shape as :func:`read_csv_points`."""
    source = path.name
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except json.JSONDecodeError as exc:
        raise InputError(f"{source}: malformed JSON at line {exc.lineno} column "
                         f"{exc.colno}: {exc.msg}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read: {exc}") from None
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection" \
            or not isinstance(doc.get("features"), list):
        raise InputError(f"{source}: must be a GeoJSON FeatureCollection of Points")
    ids, coords, works, wheres = [], [], [], []
    for k, feature in enumerate(doc["features"]):
        where = f"{source}: features[{k}]"
        geom = feature.get("geometry") if isinstance(feature, dict) else None
        if not isinstance(geom, dict) or geom.get("type") != "Point":
            raise InputError(f"{where}, column geometry: must be a Point")
        c = geom.get("coordinates")
        if not isinstance(c, list) or len(c) not in (2, 3):
            raise InputError(f"{where}, column coordinates: must be [lon, lat] or "
                             f"[lon, lat, height]")
        props = feature.get("properties") or {}
        if not isinstance(props, dict):
            raise InputError(f"{where}, column properties: must be an object")
        height = props.get("height_m", c[2] if len(c) == 3 else None)
        if height is None:
            raise InputError(f"{where}, column height_m: missing (a property or a third "
                             f"coordinate)")
        coords.append((_number(c[0], where, "lon"), _number(c[1], where, "lat"),
                       _number(height, where, "height_m")))
        ident = props.get("id")
        ids.append(None if ident is None or ident == "" else str(ident))
        work = props.get("work_s")
        works.append(None if work is None else _number(work, where, "work_s"))
        wheres.append(where)
    if not coords:
        raise InputError(f"{source}: no {kind} (the FeatureCollection has no features)")
    return ids, coords, works, wheres, _LONLAT_COLUMNS


def read_points(path: str | Path, city: City, kind: str = "tasks",
                work_s: float = DEFAULT_WORK_S) -> PointTable:
    """Read task or station points (CSV or GeoJSON) into local metres and check them.

    Parameters
    ----------
    path
        A ``.csv``, ``.geojson`` or ``.json`` file.
    city
        The city the points belong to (its georeference converts lon/lat).
    kind
        ``"tasks"`` or ``"stations"``, for messages.
    work_s
        Work time of rows without ``work_s``.

    Raises
    ------
    InputError
        One line naming the file, row and column: a value that does not parse, lon/lat
        for an unreferenced city, a point outside the city or inside a building.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        ids, coords, works, wheres, columns = read_csv_points(path, kind)
    elif suffix in (".geojson", ".json"):
        ids, coords, works, wheres, columns = read_geojson_points(path, kind)
    else:
        raise InputError(f"{path.name}: {kind} must be a .csv or .geojson file")
    abc = np.array(coords, dtype=float)
    if columns == _LONLAT_COLUMNS:
        if city.georef is None:
            raise InputError(f"{path.name}: columns lon, lat need a georeferenced city, and "
                             f"{city.name} has no crs/origin (give x, y, z in local metres, "
                             f"or import the city from OSM or lon/lat GeoJSON)")
        bad = ~((np.abs(abc[:, 0]) <= 180) & (np.abs(abc[:, 1]) <= 90))
        if bad.any():
            k = int(np.flatnonzero(bad)[0])
            column = "lon" if abs(abc[k, 0]) > 180 else "lat"
            raise InputError(f"{wheres[k]}, column {column}: not a longitude/latitude: "
                             f"{abc[k, 0]:g}, {abc[k, 1]:g}")
        xyz = city.georef.lonlat_to_xyz(abc)
    else:
        xyz = abc
    check_points(city, xyz, wheres, columns)
    work = np.array([work_s if w is None else w for w in works], dtype=float)
    return PointTable(tuple(ids), xyz, work, tuple(wheres), columns)


def check_points(city: City, xyz: np.ndarray, wheres, columns) -> None:
    """Raise InputError for the first point below ground, outside the city or in a building."""
    x0, y0, x1, y1 = city.bounds
    low = xyz[:, 2] < 0
    if low.any():
        k = int(np.flatnonzero(low)[0])
        raise InputError(f"{wheres[k]}, column {columns[2]}: height must be >= 0, got "
                         f"{xyz[k, 2]:g}")
    outside = ~((xyz[:, 0] >= x0) & (xyz[:, 0] <= x1) & (xyz[:, 1] >= y0) & (xyz[:, 1] <= y1))
    if outside.any():
        k = int(np.flatnonzero(outside)[0])
        column = columns[0] if not x0 <= xyz[k, 0] <= x1 else columns[1]
        raise InputError(f"{wheres[k]}, column {column}: the point is outside the city "
                         f"(local x {xyz[k, 0]:.1f}, y {xyz[k, 1]:.1f} m; bounds "
                         f"[{x0:g}, {y0:g}, {x1:g}, {y1:g}])")
    inside = ~city.points_clear(xyz, 0.0)
    if inside.any():
        k = int(np.flatnonzero(inside)[0])
        building = city.building_at(xyz[k])
        raise InputError(f"{wheres[k]}, column {columns[2]}: the point is inside building "
                         f"'{building}' (height {xyz[k, 2]:g} m is below its roof)")


def parse_uav(pairs: list[str] | None) -> UavModel:
    """``--uav KEY=VALUE`` options as a :class:`mctp.scenario.definition.UavModel`."""
    table: dict = {}
    for pair in pairs or []:
        key, sep, value = pair.partition("=")
        if not sep or not key:
            raise InputError(f"--uav: expected KEY=VALUE, got '{pair}'")
        try:
            table[key.strip()] = float(value)
        except ValueError:
            raise InputError(f"--uav: {key}: not a number: '{value}'") from None
    return read_table(table, UavModel, "--uav")


def _ids(given: tuple[str | None, ...], prefix: str, taken: set[str], source: str,
         wheres) -> list[str]:
    out: list[str] = []
    seen: dict[str, str] = {}
    counter = 0
    for ident, where in zip(given, wheres, strict=True):
        if ident is None:
            counter += 1
            while f"{prefix}{counter}" in taken or f"{prefix}{counter}" in seen:
                counter += 1
            ident = f"{prefix}{counter}"
        if ident in seen or ident in taken:
            raise InputError(f"{where}, column id: '{ident}' is used twice (also "
                             f"{seen.get(ident, 'a station')})")
        seen[ident] = where
        out.append(ident)
    return out


def build_scenario(city: City, tasks: PointTable, *, stations: PointTable | None = None,
                   p_median: int | None = None, uav: UavModel | None = None,
                   name: str = "scenario", city_file: str = "city.geojson",
                   network: NetworkSettings | None = None,
                   time_limit_s: float | None = None) -> Scenario:
    """A scenario from a city, task points and station points or a p-median choice.

    Parameters
    ----------
    city
        The city.
    tasks
        Task points (:func:`read_points`, or :func:`random_tasks`).
    stations
        Station points; when ``None``, ``p_median`` stations (default one per
        :data:`TASKS_PER_STATION` tasks) are chosen among the rooftop sites.
    p_median
        Number of p-median stations.
    uav, network
        Drone model and network settings (defaults when ``None``).
    name, city_file
        The scenario's name and its ``[city] file`` entry.
    time_limit_s
        Wall-clock backstop of the p-median MILP (``None``: its default,
        :data:`mctp.scenario.siting.TIME_BACKSTOP_S`; the result does not depend on it
        unless it is hit).
    """
    from mctp.scenario.presets import rooftop_sites
    from mctp.scenario.siting import TIME_BACKSTOP_S, solve_p_median

    network = network or NetworkSettings()
    if stations is not None:
        if p_median is not None:
            raise InputError("give either stations or --p-median, not both")
        station_ids = _ids(stations.ids, "s", set(), "stations", stations.where)
        station_list = [Station(i, tuple(map(float, np.round(p, 3))))
                        for i, p in zip(station_ids, stations.xyz, strict=True)]
    else:
        sites = rooftop_sites(city, network.margin_m)
        k = p_median if p_median is not None else max(1, math.ceil(len(tasks.xyz)
                                                                   / TASKS_PER_STATION))
        if not 1 <= k <= len(sites):
            raise InputError(f"--p-median: must be between 1 and the {len(sites)} rooftop "
                             f"sites of {city.name}, got {k}")
        dist = np.linalg.norm(tasks.xyz[:, None, :] - sites[None, :, :], axis=2)
        chosen = solve_p_median(dist, k, TIME_BACKSTOP_S if time_limit_s is None
                                else time_limit_s)
        station_list = [Station(f"s{n + 1}", tuple(map(float, np.round(sites[j], 3))))
                        for n, j in enumerate(chosen)]
    task_ids = _ids(tasks.ids, "i", {s.id for s in station_list}, "tasks", tasks.where)
    task_list = []
    for ident, p, w, where in zip(task_ids, tasks.xyz, tasks.work_s, tasks.where, strict=True):
        try:
            task_list.append(Task(ident, tuple(map(float, np.round(p, 3))), float(w)))
        except InputError as exc:
            raise InputError(f"{where}: {exc}") from None
    return Scenario(name=name, city=city, stations=tuple(station_list),
                    tasks=tuple(task_list), uav=uav or UavModel(), network=network,
                    city_file=city_file, source=name)


def random_tasks(city: City, n: int, seed: int, work_s: float = DEFAULT_WORK_S,
                 network: NetworkSettings | None = None) -> PointTable:
    """``n`` seeded random tasks in free space (as the presets place them)."""
    from mctp.scenario.presets import TASK_CLEARANCE_M, free_space_points

    if n < 1:
        raise InputError(f"--random-tasks: must be >= 1, got {n}")
    network = network or NetworkSettings()
    rng = np.random.default_rng(seed)
    xyz = free_space_points(city, n, rng, network.margin_m + TASK_CLEARANCE_M,
                            np.arange(30.0, 71.0, 5.0), min_spacing_m=30.0)
    where = tuple(f"random task {k + 1}" for k in range(n))
    return PointTable((None,) * n, np.round(xyz, 2), np.full(n, float(work_s)), where,
                      _LOCAL_COLUMNS)
