"""Import buildings from an OpenStreetMap PBF extract (via pyrosm).

Each building becomes a vertical prism from the ground. The roof height comes from the
``height`` tag when it parses (``"12"``, ``"12 m"``, ``"12.5m"``, ``"12,5"``, ``"40'"``,
``"40 ft"``, ``"12'6\\""``), else from ``building:levels`` (or ``levels``) times
:data:`LEVEL_HEIGHT_M`, else from a default (:data:`DEFAULT_HEIGHT_M`, about three storeys).
``min_height`` and ``building:min_level`` are ignored: a :class:`~mctp.geometry.city.buildings.City`
holds prisms that stand on the ground, so an overhang is treated as solid down to the ground
(the safe side for collision tests).

Coordinates are projected from WGS 84 longitude/latitude to a local transverse Mercator
(``+proj=tmerc``, scale 1, WGS 84 ellipsoid) whose central meridian and latitude of origin
are the centre of the data's longitude/latitude box; its scale error stays below 1e-5 within
about 25 km of the centre. The frame is then shifted so that the origin is the south-west
corner of the city's bounds (the buildings' projected box padded by ``pad_m``), so every
coordinate is positive: x east, y north, in metres.

This module also holds the pieces the other importers share: :class:`ImportReport`, the
height rules and the projection.
"""

from __future__ import annotations

import importlib
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon
from shapely.geometry.base import BaseGeometry

from mctp.errors import InputError
from mctp.geometry.city.buildings import DEFAULT_BOUNDS_PAD_M, City
from mctp.geometry.city.georeference import WGS84, Georef

#: Roof height (m) of a building that gives neither a height nor a number of levels.
DEFAULT_HEIGHT_M = 10.0

#: Height (m) of one storey, for heights derived from ``building:levels``.
LEVEL_HEIGHT_M = 3.0

#: Footprint parts smaller than this (m^2) are dropped as slivers.
MIN_FOOTPRINT_AREA_M2 = 1.0

_FEET_M = 0.3048
_INCH_M = 0.0254
_NUMBER = r"(\d+(?:[.,]\d*)?|[.,]\d+)"
_METRES_RE = re.compile(rf"^{_NUMBER}\s*(?:m|metres?|meters?)?$", re.IGNORECASE)
_FEET_RE = re.compile(
    rf"^{_NUMBER}\s*(?:'|ft|feet|foot)\s*(?:{_NUMBER}\s*(?:\"|''|in|inch|inches))?$",
    re.IGNORECASE)


class MissingDependencyError(InputError, ImportError):
    """An optional library that an importer needs is not installed."""


def require(module: str, pip_name: str, purpose: str) -> ModuleType:
    """Import an optional library, or raise a one-line error naming the pip package.

    Parameters
    ----------
    module
        The module to import, e.g. ``"pyrosm"``.
    pip_name
        The package that provides it, e.g. ``"pyrosm"``.
    purpose
        What it is needed for, e.g. ``"reading OSM PBF files"``.

    Returns
    -------
    ModuleType
        The imported module.

    Raises
    ------
    MissingDependencyError
        When the module cannot be imported.
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingDependencyError(
            f"{purpose} needs the '{module}' library ({exc}); install it with "
            f"'pip install {pip_name}'") from None


def one_line(text: object) -> str:
    """``str(text)`` with all whitespace runs, newlines included, collapsed to one space."""
    return " ".join(str(text).split())


def check_file(path: str | Path) -> Path:
    """Return ``path`` as a Path, or raise InputError when it is not an existing file."""
    path = Path(path)
    if not path.exists():
        raise InputError(f"{path}: no such file")
    if not path.is_file():
        raise InputError(f"{path}: is not a file")
    return path


@dataclass(frozen=True)
class ImportReport:
    """What an importer did: counts of inputs, buildings, height sources and drops.

    ``heights_from_tag + heights_from_levels + heights_from_default + heights_from_geometry``
    equals ``buildings``. A multi-part input feature gives one building per part.

    Attributes
    ----------
    source
        The file name.
    features
        Input features read (OSM buildings, GeoJSON features, mesh components).
    buildings
        Buildings (prisms) in the returned city.
    heights_from_tag
        Heights taken from a ``height`` tag or a ``height_m``/``height`` property.
    heights_from_levels
        Heights from ``building:levels`` (or ``levels``) times the storey height.
    heights_from_default
        Heights set to the default.
    heights_from_geometry
        Heights measured on a mesh.
    repaired
        Input features whose invalid geometry was repaired with ``shapely.make_valid``.
    dropped_invalid
        Input features dropped because their geometry had no polygonal part.
    dropped_small
        Footprint parts dropped because they were under the minimum area (or, for meshes,
        under the minimum height).
    dropped_duplicate
        Input features dropped because their id was already used.
    projection
        The local frame's CRS (a PROJ string, also the city's ``georef.crs``), or
        ``"none"`` when the input was already in local metres.
    """

    source: str
    features: int
    buildings: int
    heights_from_tag: int = 0
    heights_from_levels: int = 0
    heights_from_default: int = 0
    heights_from_geometry: int = 0
    repaired: int = 0
    dropped_invalid: int = 0
    dropped_small: int = 0
    dropped_duplicate: int = 0
    projection: str = "none"

    def summary(self) -> str:
        """A one-line summary for logs."""
        text = (f"{self.source}: {self.buildings} buildings from {self.features} features; "
                f"heights from tag {self.heights_from_tag}, levels {self.heights_from_levels}, "
                f"default {self.heights_from_default}")
        if self.heights_from_geometry:
            text += f", geometry {self.heights_from_geometry}"
        text += (f"; repaired {self.repaired}, dropped {self.dropped_invalid} invalid, "
                 f"{self.dropped_small} small, {self.dropped_duplicate} duplicate")
        return text


# ---------------------------------------------------------------------- heights


def parse_height(value: object) -> float | None:
    """Parse an OSM-style height into metres, or return None when it does not parse.

    Numbers are metres. Strings may carry a unit: ``"12"``, ``"12 m"``, ``"12.5m"``,
    ``"12,5"`` (decimal comma), ``"12 metres"``, ``"40'"``, ``"40 ft"``, ``"12'6\\""``
    (feet and inches). Of a list such as ``"12;15"`` the first value is used.

    Parameters
    ----------
    value
        A tag or property value.

    Returns
    -------
    float or None
        The height in metres when it is finite and > 0, else None.
    """
    if isinstance(value, bool) or value is None:
        return None
    if isinstance(value, int | float | np.integer | np.floating):
        height = float(value)
    elif isinstance(value, str):
        text = value.split(";")[0].strip()
        if m := _METRES_RE.match(text):
            height = _to_float(m.group(1))
        elif m := _FEET_RE.match(text):
            height = _to_float(m.group(1)) * _FEET_M
            if m.group(2):
                height += _to_float(m.group(2)) * _INCH_M
        else:
            return None
    else:
        return None
    return height if math.isfinite(height) and height > 0 else None


def parse_levels(value: object) -> float | None:
    """Parse a number of storeys (``building:levels``), or return None when it does not.

    Parameters
    ----------
    value
        A number or a string such as ``"3"``, ``"3.5"`` or ``"3;4"`` (the first is used).

    Returns
    -------
    float or None
        The number of levels when it is finite and > 0, else None.
    """
    if isinstance(value, bool) or value is None:
        return None
    if isinstance(value, int | float | np.integer | np.floating):
        levels = float(value)
    elif isinstance(value, str):
        text = value.split(";")[0].strip()
        if not re.fullmatch(_NUMBER, text):
            return None
        levels = _to_float(text)
    else:
        return None
    return levels if math.isfinite(levels) and levels > 0 else None


def _to_float(text: str) -> float:
    return float(text.replace(",", "."))


def building_height(height: object = None, levels: object = None, *,
                    default_height_m: float = DEFAULT_HEIGHT_M,
                    level_height_m: float = LEVEL_HEIGHT_M) -> tuple[float, str]:
    """The roof height of a building and where it came from.

    Parameters
    ----------
    height
        The ``height`` tag value, parsed with :func:`parse_height`.
    levels
        The ``building:levels`` value, parsed with :func:`parse_levels`.
    default_height_m
        The height when neither parses.
    level_height_m
        The height of one storey.

    Returns
    -------
    tuple of (float, str)
        The height in metres and its source: ``"tag"``, ``"levels"`` or ``"default"``.
    """
    parsed = parse_height(height)
    if parsed is not None:
        return parsed, "tag"
    n_levels = parse_levels(levels)
    if n_levels is not None:
        return n_levels * level_height_m, "levels"
    return float(default_height_m), "default"


def check_height_parameters(source: str, default_height_m: float,
                            level_height_m: float) -> None:
    """Raise InputError when the default or storey height is not a finite number > 0."""
    for field, value in (("default_height_m", default_height_m),
                         ("level_height_m", level_height_m)):
        if (isinstance(value, bool) or not isinstance(value, int | float)
                or not math.isfinite(value) or value <= 0):
            raise InputError(f"{source}: {field} must be a finite number > 0, got {value!r}")


# ---------------------------------------------------------------------- projection


def project_to_local(geoms: Sequence[BaseGeometry], *, src_crs: str = "EPSG:4326",
                     pad_m: float = DEFAULT_BOUNDS_PAD_M, source: str = "input",
                     ) -> tuple[list[BaseGeometry], tuple[float, float, float, float], Georef]:
    """Project geometries to a georeferenced local metric frame with a south-west origin.

    The frame is :meth:`mctp.geometry.city.georeference.Georef.for_lonlat`'s: an azimuthal
    equidistant projection
    (WGS 84) centred on the geometries' longitude/latitude box, with (0, 0) at the
    south-west corner of the projected box padded by ``pad_m``.

    Parameters
    ----------
    geoms
        Geometries in ``src_crs`` (x = longitude, y = latitude for a geographic CRS).
    src_crs
        Anything :meth:`pyproj.CRS.from_user_input` accepts.
    pad_m
        How far the returned bounds reach past the geometries, in metres.
    source
        The file name, for error messages.

    Returns
    -------
    tuple
        The projected geometries, the bounds ``(0, 0, xmax, ymax)`` and the
        georeference of the local frame.
    """
    pyproj = require("pyproj", "pyproj", "projecting to metres")
    arr = np.array(list(geoms), dtype=object)
    to_lonlat = pyproj.Transformer.from_crs(src_crs, WGS84, always_xy=True)

    def lonlat(xy: np.ndarray) -> np.ndarray:
        return np.column_stack(to_lonlat.transform(xy[:, 0], xy[:, 1]))

    arr = shapely.transform(arr, lonlat)
    coords = shapely.get_coordinates(arr)
    lon0, lat0, lon1, lat1 = shapely.total_bounds(arr)
    if not (np.isfinite([lon0, lat0, lon1, lat1]).all() and -90 <= lat0 <= lat1 <= 90
            and -180 <= lon0 <= lon1 <= 180):
        raise InputError(f"{source}: coordinates are not valid longitudes/latitudes: box "
                         f"[{lon0}, {lat0}, {lon1}, {lat1}]")
    georef = Georef.for_lonlat(coords[:, 0], coords[:, 1], pad_m, source_crs=str(src_crs))

    def local(xy: np.ndarray) -> np.ndarray:
        return np.column_stack(georef.to_local(xy[:, 0], xy[:, 1])[:2])

    arr = shapely.transform(arr, local)
    x0, y0, x1, y1 = shapely.total_bounds(arr)
    if not np.isfinite([x0, y0, x1, y1]).all():
        raise InputError(f"{source}: coordinates cannot be projected to metres "
                         f"from {src_crs}")
    bounds = (0.0, 0.0, float(x1 + pad_m), float(y1 + pad_m))
    return list(arr), bounds, georef


# ---------------------------------------------------------------------- footprints


def footprint_parts(geom: BaseGeometry, *, min_area_m2: float = MIN_FOOTPRINT_AREA_M2,
                    ) -> tuple[list[Polygon], bool, int]:
    """Valid polygon parts of a footprint, repairing it when needed.

    Parameters
    ----------
    geom
        A Polygon or MultiPolygon in metres.
    min_area_m2
        Parts smaller than this are dropped.

    Returns
    -------
    tuple
        ``(parts, repaired, n_small)``: the kept parts, whether ``shapely.make_valid``
        was applied, and how many parts were dropped as too small. No parts and
        ``n_small == 0`` means the geometry had nothing polygonal.
    """
    repaired = False
    if geom is None or geom.is_empty:
        return [], repaired, 0
    if not geom.is_valid:
        geom = shapely.make_valid(geom)
        repaired = True
    polys = [g for g in _polygons_in(geom) if not g.is_empty]
    kept = [p for p in polys if p.area >= min_area_m2]
    return kept, repaired, len(polys) - len(kept)


def _polygons_in(geom: BaseGeometry) -> list[Polygon]:
    if isinstance(geom, Polygon):
        return [geom]
    if isinstance(geom, MultiPolygon):
        return list(geom.geoms)
    if hasattr(geom, "geoms"):  # GeometryCollection from make_valid
        return [p for g in geom.geoms for p in _polygons_in(g)]
    return []


# ---------------------------------------------------------------------- OSM


def import_osm(path: str | Path, *, default_height_m: float = DEFAULT_HEIGHT_M,
               level_height_m: float = LEVEL_HEIGHT_M,
               min_area_m2: float = MIN_FOOTPRINT_AREA_M2,
               pad_m: float = DEFAULT_BOUNDS_PAD_M,
               name: str | None = None) -> tuple[City, ImportReport]:
    """Read the buildings of an OSM PBF extract into a City.

    Parameters
    ----------
    path
        An ``.osm.pbf`` file.
    default_height_m
        Height of buildings with neither a usable ``height`` nor ``building:levels``.
    level_height_m
        Height of one storey.
    min_area_m2
        Footprint parts smaller than this are dropped.
    pad_m
        How far the city's bounds reach past the buildings.
    name
        The city's name; the file name by default.

    Returns
    -------
    tuple of (City, ImportReport)
        The city (ids like ``w123`` for ways and ``r45`` for relations, ``w123.2`` for the
        second part of a multi-part footprint) and the counts.

    Raises
    ------
    InputError
        When the file is missing or not a valid PBF, pyrosm is missing, or there are no
        buildings.
    """
    path = check_file(path)
    source = path.name
    check_height_parameters(source, default_height_m, level_height_m)
    pyrosm = require("pyrosm", "pyrosm", "reading OSM PBF files")
    try:
        frame = pyrosm.OSM(str(path)).get_buildings()
    except MemoryError:
        raise
    except Exception as exc:  # noqa: BLE001 - pyrosm raises many kinds on bad files
        raise InputError(f"{source}: cannot read the OSM PBF file: "
                         f"{type(exc).__name__}: {one_line(exc)}") from None
    if frame is None or len(frame) == 0:
        raise InputError(f"{source}: no buildings in the OSM extract")

    def column(key: str) -> list:
        return list(frame[key]) if key in frame.columns else [None] * len(frame)

    osm_ids = column("id")
    osm_types = column("osm_type")
    heights_tag = column("height")
    levels = [lv if _present(lv) else alt
              for lv, alt in zip(column("building:levels"), column("levels"), strict=True)]
    geoms = [g if isinstance(g, Polygon | MultiPolygon) else None for g in frame.geometry]
    keep = [k for k, g in enumerate(geoms) if g is not None and not g.is_empty]
    if not keep:
        raise InputError(f"{source}: no buildings with a polygon footprint in the OSM extract")
    projected, bounds, georef = project_to_local([geoms[k] for k in keep], pad_m=pad_m,
                                               source=source)

    footprints: list[Polygon] = []
    heights: list[float] = []
    ids: list[str] = []
    seen: set[str] = set()
    counts = dict(tag=0, levels=0, default=0)
    repaired = dropped_invalid = dropped_small = dropped_duplicate = 0
    dropped_invalid += len(geoms) - len(keep)
    for k, geom in zip(keep, projected, strict=True):
        kind = str(osm_types[k] or "way")[:1].lower()
        base = f"{kind}{osm_ids[k]}"
        if base in seen:
            dropped_duplicate += 1
            continue
        seen.add(base)
        parts, was_repaired, n_small = footprint_parts(geom, min_area_m2=min_area_m2)
        repaired += was_repaired
        dropped_small += n_small
        if not parts:
            dropped_invalid += n_small == 0
            continue
        height, how = building_height(heights_tag[k], levels[k],
                                      default_height_m=default_height_m,
                                      level_height_m=level_height_m)
        for p, part in enumerate(parts):
            footprints.append(part)
            heights.append(height)
            ids.append(base if len(parts) == 1 else f"{base}.{p + 1}")
            counts[how] += 1
    if not footprints:
        raise InputError(f"{source}: no buildings left after dropping {dropped_invalid} "
                         f"invalid and {dropped_small} small footprints")
    city = City.from_footprints(footprints, heights, ids, bounds, name=name or source,
                                georef=georef)
    report = ImportReport(
        source=source, features=len(frame), buildings=len(city),
        heights_from_tag=counts["tag"], heights_from_levels=counts["levels"],
        heights_from_default=counts["default"], repaired=repaired,
        dropped_invalid=dropped_invalid, dropped_small=dropped_small,
        dropped_duplicate=dropped_duplicate, projection=georef.crs)
    return city, report


def _present(value: object) -> bool:
    if value is None:
        return False
    if isinstance(value, float) and math.isnan(value):
        return False
    return not (isinstance(value, str) and not value.strip())
