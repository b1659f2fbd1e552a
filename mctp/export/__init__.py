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

import importlib
from dataclasses import dataclass
from pathlib import Path

from mctp.errors import InputError, closest_hint
from mctp.export.geoplan import GeoPlan, export_georef, geo_plan, parse_start


@dataclass(frozen=True)
class ExportFormat:
    """One export format: its writer, imported on first use, and what it writes.

    ``writer`` is ``"module:function"``; the function takes ``(plan, path, **options)`` and
    returns the paths it wrote. ``directory``: it writes a directory (else one file).
    ``options``: the keyword options of :func:`export_plan` that it takes.
    """

    writer: str
    directory: bool = False
    options: tuple[str, ...] = ()


#: The registry of export formats: a new format is a module and one line here.
EXPORTERS = {
    "geojson": ExportFormat("mctp.export.geojson:write_geojson"),
    "kml": ExportFormat("mctp.export.kml:write_kml"),
    "czml": ExportFormat("mctp.export.czml:write_czml"),
    "qgc": ExportFormat("mctp.export.qgc:write_qgc", directory=True),
    "f3548": ExportFormat("mctp.export.f3548:write_f3548", options=("min_duration_s",)),
}

EXPORT_FORMATS = tuple(EXPORTERS)

__all__ = ["EXPORTERS", "EXPORT_FORMATS", "ExportFormat", "GeoPlan", "check_format",
           "export_georef", "export_plan", "geo_plan", "parse_start"]


def check_format(fmt: str) -> str:
    """Return ``fmt`` when it is one of :data:`EXPORT_FORMATS`, else raise InputError."""
    if fmt not in EXPORTERS:
        raise InputError(f"--format: unknown export format '{fmt}'; choose from: "
                         f"{', '.join(EXPORT_FORMATS)}" + closest_hint(fmt, EXPORT_FORMATS))
    return fmt


def export_plan(plan: GeoPlan, fmt: str, out: str | Path, **options) -> list[Path]:
    """Write ``plan`` as ``fmt`` to ``out`` (a directory for a directory format); return
    the paths.

    ``options`` are passed to the formats that take them (``min_duration_s`` for
    ``f3548``); ``None`` means the writer's default.
    """
    spec = EXPORTERS[check_format(fmt)]
    out = Path(out)
    if spec.directory:
        if out.exists() and not out.is_dir():
            raise InputError(f"{out}: --format {fmt} writes a directory, and this is a file")
    else:
        if out.is_dir():
            raise InputError(f"{out}: is a directory; --format {fmt} writes one file")
        out.parent.mkdir(parents=True, exist_ok=True)
    module, _, name = spec.writer.partition(":")
    writer = getattr(importlib.import_module(module), name)
    return writer(plan, out, **{key: value for key, value in options.items()
                                if key in spec.options and value is not None})
