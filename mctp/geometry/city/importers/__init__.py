"""Import a :class:`~mctp.geometry.city.buildings.City` from OSM, GeoJSON footprints or a mesh.

:func:`import_city` picks the importer from the file suffix:

- ``.osm.pbf``, ``.pbf``: OpenStreetMap buildings (:func:`import_osm`, needs pyrosm);
- ``.geojson``, ``.json``: footprint polygons in longitude/latitude or metres
  (:func:`import_geojson`);
- ``.obj``, ``.stl``, ``.glb``, ``.gltf``, ``.ply``: triangle meshes (:func:`import_mesh`,
  needs trimesh).

Each importer returns the city and an :class:`ImportReport`; :func:`import_city` logs the
report at INFO level and returns the city. pyrosm, pyproj and trimesh are imported only
when needed.
"""

from __future__ import annotations

import logging
from pathlib import Path

from mctp.errors import InputError
from mctp.geometry.city.buildings import City
from mctp.geometry.city.importers.geojson_footprints import footprints_from_geojson, import_geojson
from mctp.geometry.city.importers.mesh import (
    MESH_SUFFIXES,
    city_to_mesh,
    city_to_scene,
    export_city_mesh,
    import_mesh,
)
from mctp.geometry.city.importers.osm import (
    DEFAULT_HEIGHT_M,
    LEVEL_HEIGHT_M,
    ImportReport,
    MissingDependencyError,
    building_height,
    check_file,
    import_osm,
    parse_height,
    parse_levels,
)

__all__ = [
    "DEFAULT_HEIGHT_M",
    "LEVEL_HEIGHT_M",
    "SUPPORTED_SUFFIXES",
    "ImportReport",
    "MissingDependencyError",
    "building_height",
    "city_to_mesh",
    "city_to_scene",
    "export_city_mesh",
    "footprints_from_geojson",
    "import_city",
    "import_city_with_report",
    "import_geojson",
    "import_mesh",
    "import_osm",
    "parse_height",
    "parse_levels",
]

logger = logging.getLogger(__name__)

#: File suffixes :func:`import_city` understands.
SUPPORTED_SUFFIXES = (".osm.pbf", ".pbf", ".geojson", ".json", *MESH_SUFFIXES)


def import_city_with_report(path: str | Path, *, default_height_m: float = DEFAULT_HEIGHT_M,
                            name: str | None = None) -> tuple[City, ImportReport]:
    """Import a city from a file, choosing the importer by suffix; also return the counts.

    Parameters
    ----------
    path
        The file; see :data:`SUPPORTED_SUFFIXES`.
    default_height_m
        Height of buildings whose height is not given (OSM and GeoJSON only).
    name
        The city's name; the file name by default.

    Returns
    -------
    tuple of (City, ImportReport)
        The city and what the importer did.

    Raises
    ------
    InputError
        For a missing file, an unknown suffix, or anything the importer rejects.
    """
    path = check_file(path)
    lower = path.name.lower()
    if lower.endswith(".pbf"):
        return import_osm(path, default_height_m=default_height_m, name=name)
    if lower.endswith((".geojson", ".json")):
        return import_geojson(path, default_height_m=default_height_m, name=name)
    if lower.endswith(MESH_SUFFIXES):
        return import_mesh(path, name=name)
    raise InputError(f"{path.name}: unknown city file format '{path.suffix}'; supported: "
                     f"{', '.join(SUPPORTED_SUFFIXES)}")


def import_city(path: str | Path, *, default_height_m: float = DEFAULT_HEIGHT_M,
                name: str | None = None) -> City:
    """Import a city from an OSM PBF, GeoJSON footprints or mesh file (by suffix).

    The :class:`ImportReport` is logged at INFO level on the ``mctp.geometry.city.importers``
    logger; use :func:`import_city_with_report` to get it.

    Parameters
    ----------
    path
        The file; see :data:`SUPPORTED_SUFFIXES`.
    default_height_m
        Height of buildings whose height is not given (OSM and GeoJSON only).
    name
        The city's name; the file name by default.

    Returns
    -------
    City
        The buildings in a local metric frame.

    Raises
    ------
    InputError
        For a missing file, an unknown suffix, or anything the importer rejects.
    """
    city, report = import_city_with_report(path, default_height_m=default_height_m, name=name)
    logger.info("%s", report.summary())
    return city
