"""Import building footprints from a GeoJSON FeatureCollection of (Multi)Polygons.

The coordinates are either longitude/latitude or local metres:

- With ``crs=None`` (the default) a ``crs`` member naming a CRS is used when the file has
  one (``EPSG:4326``, ``urn:ogc:def:crs:OGC:1.3:CRS84``, a UTM zone, ...). Otherwise the
  coordinates are taken as longitude/latitude when all of them lie in
  [-180, 180] x [-90, 90] and their extent is at most :data:`LONLAT_MAX_EXTENT_DEG` degrees
  each way (a city, not a few metres), and as local metres otherwise.
- ``crs="local"`` forces local metres; any other string is passed to pyproj
  (``"EPSG:4326"``, ``"OGC:CRS84"``, ``"EPSG:25832"``, ...).

Coordinates in a CRS are projected as for OSM (see :mod:`mctp.geometry.city.importers.osm`): to
an azimuthal equidistant frame centred on the data (:mod:`mctp.geometry.city.georeference`), with
the origin at
the south-west corner of the padded bounds, and the city keeps that georeference. Local
metres are kept as they are, and so is a ``bbox`` member then; such a city is
unreferenced.

The roof height comes from the first property present of ``height_m``, ``height`` (a number
of metres, or a string such as ``"12 m"``), ``building:levels`` or ``levels`` (times the
storey height), else the default. A height or level count that is present but not a finite
number > 0 is an error.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon, shape

from mctp.errors import InputError
from mctp.geometry.city.buildings import DEFAULT_BOUNDS_PAD_M, City
from mctp.geometry.city.importers.osm import (
    DEFAULT_HEIGHT_M,
    LEVEL_HEIGHT_M,
    MIN_FOOTPRINT_AREA_M2,
    ImportReport,
    check_file,
    check_height_parameters,
    footprint_parts,
    one_line,
    parse_height,
    parse_levels,
    project_to_local,
    require,
)

#: Largest extent (degrees, each way) of coordinates that are taken as longitude/latitude.
LONLAT_MAX_EXTENT_DEG = 2.0

_HEIGHT_KEYS = ("height_m", "height")
_LEVEL_KEYS = ("building:levels", "levels")


def import_geojson(path: str | Path, *, default_height_m: float = DEFAULT_HEIGHT_M,
                   level_height_m: float = LEVEL_HEIGHT_M, crs: str | None = None,
                   min_area_m2: float = MIN_FOOTPRINT_AREA_M2,
                   pad_m: float = DEFAULT_BOUNDS_PAD_M,
                   name: str | None = None) -> tuple[City, ImportReport]:
    """Read a GeoJSON file of building footprints into a City.

    Parameters
    ----------
    path
        A ``.geojson`` or ``.json`` file holding a FeatureCollection.
    default_height_m
        Height of features with no height or levels property.
    level_height_m
        Height of one storey.
    crs
        ``None`` to use the file's ``crs`` member or detect longitude/latitude,
        ``"local"`` for coordinates already in metres, or a CRS for pyproj.
    min_area_m2
        Footprint parts smaller than this are dropped.
    pad_m
        How far the bounds of a projected city reach past the buildings.
    name
        The city's name; the file name by default.

    Returns
    -------
    tuple of (City, ImportReport)
        The city and the counts.

    Raises
    ------
    InputError
        With a one-line message naming the file (and the feature) for a missing file,
        malformed JSON, a document that is not a FeatureCollection, a feature without a
        (polygonal) geometry, a bad height, or no buildings.
    """
    path = check_file(path)
    source = path.name
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except json.JSONDecodeError as exc:
        raise InputError(f"{source}: malformed JSON at line {exc.lineno} column {exc.colno} "
                         f"(char {exc.pos}): {exc.msg}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{source}: cannot read: {one_line(exc)}") from None
    return footprints_from_geojson(doc, source=source, default_height_m=default_height_m,
                                   level_height_m=level_height_m, crs=crs,
                                   min_area_m2=min_area_m2, pad_m=pad_m, name=name)


def footprints_from_geojson(doc: object, *, source: str = "footprints.geojson",
                            default_height_m: float = DEFAULT_HEIGHT_M,
                            level_height_m: float = LEVEL_HEIGHT_M, crs: str | None = None,
                            min_area_m2: float = MIN_FOOTPRINT_AREA_M2,
                            pad_m: float = DEFAULT_BOUNDS_PAD_M,
                            name: str | None = None) -> tuple[City, ImportReport]:
    """Build a City from a parsed GeoJSON FeatureCollection; errors name ``source``.

    Parameters
    ----------
    doc
        The parsed JSON document.
    source
        The file name for messages and the default city name.
    default_height_m, level_height_m, crs, min_area_m2, pad_m, name
        As for :func:`import_geojson`.

    Returns
    -------
    tuple of (City, ImportReport)
        The city and the counts.
    """
    check_height_parameters(source, default_height_m, level_height_m)
    if not isinstance(doc, dict) or doc.get("type") != "FeatureCollection":
        got = doc.get("type") if isinstance(doc, dict) else type(doc).__name__
        raise InputError(f"{source}: must be a GeoJSON FeatureCollection, got {got!r}")
    features = doc.get("features")
    if not isinstance(features, list):
        raise InputError(f"{source}: features must be a list")
    if not features:
        raise InputError(f"{source}: no buildings (the FeatureCollection has no features)")

    geoms, base_ids, heights, hows = [], [], [], []
    for k, feature in enumerate(features):
        geom, fid, height, how = _read_feature(feature, k, source, default_height_m,
                                               level_height_m)
        geoms.append(geom)
        base_ids.append(fid)
        heights.append(height)
        hows.append(how)
    seen: dict[str, int] = {}
    for k, fid in enumerate(base_ids):
        if fid in seen:
            raise InputError(f"{source}: features[{k}] (id '{fid}'): id is already used by "
                             f"features[{seen[fid]}]")
        seen[fid] = k

    src_crs = _source_crs(doc, geoms, crs, source)
    georef = None
    if src_crs is None:
        bounds = _bbox(doc, source)
        projection = "none"
    else:
        geoms, bounds, georef = project_to_local(geoms, src_crs=src_crs, pad_m=pad_m,
                                                 source=source)
        projection = georef.crs

    footprints: list[Polygon] = []
    out_heights: list[float] = []
    ids: list[str] = []
    counts = dict(tag=0, levels=0, default=0)
    repaired = dropped_invalid = dropped_small = 0
    for geom, fid, height, how in zip(geoms, base_ids, heights, hows, strict=True):
        parts, was_repaired, n_small = footprint_parts(geom, min_area_m2=min_area_m2)
        repaired += was_repaired
        dropped_small += n_small
        dropped_invalid += not parts and n_small == 0
        for p, part in enumerate(parts):
            footprints.append(part)
            out_heights.append(height)
            ids.append(fid if len(parts) == 1 else f"{fid}.{p + 1}")
            counts[how] += 1
    if not footprints:
        hint = "; if the coordinates are degrees, pass crs='EPSG:4326'" \
            if projection == "none" and dropped_small else ""
        raise InputError(f"{source}: no buildings left after dropping {dropped_invalid} "
                         f"invalid and {dropped_small} small footprints{hint}")
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise InputError(f"{source}: building id '{dup}' is used twice (a multi-part "
                         f"feature's part ids are ID.1, ID.2, ...)")
    city = City.from_footprints(footprints, out_heights, ids, bounds, name=name or source,
                                georef=georef)
    report = ImportReport(
        source=source, features=len(features), buildings=len(city),
        heights_from_tag=counts["tag"], heights_from_levels=counts["levels"],
        heights_from_default=counts["default"], repaired=repaired,
        dropped_invalid=dropped_invalid, dropped_small=dropped_small, projection=projection)
    return city, report


def _read_feature(feature: object, k: int, source: str, default_height_m: float,
                  level_height_m: float) -> tuple[Polygon | MultiPolygon, str, float, str]:
    """Geometry, id, height and height source of ``features[k]``, or an InputError."""
    if not isinstance(feature, dict):
        raise InputError(f"{source}: features[{k}]: must be a GeoJSON Feature object, "
                         f"got {type(feature).__name__}")
    props = feature.get("properties")
    if props is None:
        props = {}
    if not isinstance(props, dict):
        raise InputError(f"{source}: features[{k}]: properties must be an object")
    raw_id = props.get("id", feature.get("id"))
    fid = f"b{k + 1}" if raw_id is None else str(raw_id)
    where = f"{source}: features[{k}]" + ("" if raw_id is None else f" (id '{fid}')")

    geometry = feature.get("geometry")
    if not geometry:
        raise InputError(f"{where}: feature has no geometry")
    gtype = geometry.get("type") if isinstance(geometry, dict) else type(geometry).__name__
    if gtype not in ("Polygon", "MultiPolygon"):
        raise InputError(f"{where}: geometry must be a Polygon or MultiPolygon, got {gtype!r}")
    try:
        geom = shape(geometry)
        coords = shapely.get_coordinates(geom)
    except Exception as exc:  # noqa: BLE001 - shapely raises many kinds
        raise InputError(f"{where}: geometry is not a valid GeoJSON {gtype} "
                         f"({one_line(exc)})") from None
    if geom.is_empty:
        raise InputError(f"{where}: geometry is empty")
    if not np.isfinite(coords).all():
        raise InputError(f"{where}: geometry has non-finite coordinates")

    for key in _HEIGHT_KEYS:
        if props.get(key) is not None:
            value = props[key]
            height = parse_height(value) if key == "height" else _number(value)
            if height is None or not math.isfinite(height) or height <= 0:
                raise InputError(f"{where}: {key} must be a finite number > 0, got {value!r}")
            return geom, fid, height, "tag"
    for key in _LEVEL_KEYS:
        if props.get(key) is not None:
            value = props[key]
            levels = parse_levels(value)
            if levels is None:
                raise InputError(f"{where}: {key} must be a finite number > 0, got {value!r}")
            return geom, fid, levels * level_height_m, "levels"
    return geom, fid, float(default_height_m), "default"


def _number(value: object) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value)


def _source_crs(doc: dict, geoms: list, crs: str | None, source: str) -> str | None:
    """The CRS to project from, or None for local metres."""
    if crs is not None:
        if str(crs).lower() in ("local", "metres", "meters", "m"):
            return None
        return _checked_crs(str(crs), source, "crs parameter")
    member = doc.get("crs")
    if member is not None:
        crs_name = None
        if isinstance(member, dict) and isinstance(member.get("properties"), dict):
            crs_name = member["properties"].get("name")
        if not isinstance(crs_name, str):
            raise InputError(f"{source}: crs must be {{\"type\": \"name\", \"properties\": "
                             f"{{\"name\": \"EPSG:...\"}}}}, got {json.dumps(member)[:80]}")
        return _checked_crs(crs_name, source, "crs")
    x0, y0, x1, y1 = shapely.total_bounds(np.array(geoms, dtype=object))
    in_range = x0 >= -180 and x1 <= 180 and y0 >= -90 and y1 <= 90
    small = x1 - x0 <= LONLAT_MAX_EXTENT_DEG and y1 - y0 <= LONLAT_MAX_EXTENT_DEG
    return "EPSG:4326" if in_range and small else None


def _checked_crs(name: str, source: str, field: str) -> str:
    pyproj = require("pyproj", "pyproj", "projecting to metres")
    try:
        pyproj.CRS.from_user_input(name)
    except Exception:  # noqa: BLE001 - pyproj.exceptions.CRSError and friends
        raise InputError(f"{source}: {field}: unknown CRS {name!r}") from None
    return name


def _bbox(doc: dict, source: str) -> tuple[float, float, float, float] | None:
    bbox = doc.get("bbox")
    if bbox is None:
        return None
    if (not isinstance(bbox, list) or len(bbox) != 4
            or not all(isinstance(v, int | float) and not isinstance(v, bool) for v in bbox)):
        raise InputError(f"{source}: bbox must be [xmin, ymin, xmax, ymax], got {bbox!r}")
    return tuple(float(v) for v in bbox)
