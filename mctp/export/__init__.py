"""Exports of a plan to formats that drone and UTM software read.

:func:`export_plan` writes a :class:`~mctp.export.geoplan.GeoPlan` (a plan placed on the
globe) in one of :data:`EXPORT_FORMATS`:

- ``geojson`` (:mod:`mctp.export.geojson`): one LineString per drone with per-vertex
  times, tasks and stations as Points;
- ``kml`` (:mod:`mctp.export.kml`): a gx:Track per drone, placemarks;
- ``czml`` (:mod:`mctp.export.czml`): a Cesium document with a clock and sampled
  positions;
- ``qgc`` (:mod:`mctp.export.qgc`): a directory of QGroundControl ``.plan`` files;
- ``f3548`` (:mod:`mctp.export.f3548`): ASTM F3548-21 operational intents, checked by
  :func:`mctp.export.intents_check.check_intents`.
"""

from __future__ import annotations

from pathlib import Path

from mctp.errors import InputError, closest_hint
from mctp.export.geoplan import GeoPlan, export_georef, geo_plan, parse_start

EXPORT_FORMATS = ("geojson", "kml", "czml", "qgc", "f3548")

__all__ = ["EXPORT_FORMATS", "GeoPlan", "check_format", "export_georef", "export_plan",
           "geo_plan", "parse_start"]


def check_format(fmt: str) -> str:
    """Return ``fmt`` when it is one of :data:`EXPORT_FORMATS`, else raise InputError."""
    if fmt not in EXPORT_FORMATS:
        raise InputError(f"--format: unknown export format '{fmt}'; choose from: "
                         f"{', '.join(EXPORT_FORMATS)}" + closest_hint(fmt, EXPORT_FORMATS))
    return fmt


def export_plan(plan: GeoPlan, fmt: str, out: str | Path, **options) -> list[Path]:
    """Write ``plan`` as ``fmt`` to ``out`` (a directory for ``qgc``); return the paths.

    ``options``: ``min_duration_s`` for ``f3548``.
    """
    check_format(fmt)
    out = Path(out)
    if fmt == "qgc":
        if out.exists() and not out.is_dir():
            raise InputError(f"{out}: --format qgc writes a directory, and this is a file")
    else:
        if out.is_dir():
            raise InputError(f"{out}: is a directory; --format {fmt} writes one file")
        out.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "geojson":
        from mctp.export.geojson import write_geojson

        return write_geojson(plan, out)
    if fmt == "kml":
        from mctp.export.kml import write_kml

        return write_kml(plan, out)
    if fmt == "czml":
        from mctp.export.czml import write_czml

        return write_czml(plan, out)
    if fmt == "qgc":
        from mctp.export.qgc import write_qgc

        return write_qgc(plan, out)
    from mctp.export.f3548 import DEFAULT_MIN_VOLUME_S, write_f3548

    return write_f3548(plan, out, options.get("min_duration_s", DEFAULT_MIN_VOLUME_S))
