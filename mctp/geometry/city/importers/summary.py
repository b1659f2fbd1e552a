"""The one-line summary that ``mctp city import`` prints: where the heights came from and
what was dropped or repaired, so that a city mostly of default heights is not mistaken
for a measured one."""

from __future__ import annotations

from mctp.geometry.city.importers.osm import DEFAULT_HEIGHT_M, ImportReport


def import_summary(city, report: ImportReport, default_height_m: float | None = None) -> str:
    """``imported N buildings from F (...); heights: ...; footprints: ...``.

    Parameters
    ----------
    city
        The imported :class:`mctp.geometry.city.buildings.City`.
    report
        The importer's counts.
    default_height_m
        The default height used (None: the importers' default).
    """
    n = max(report.buildings, 1)
    default = DEFAULT_HEIGHT_M if default_height_m is None else default_height_m

    def share(count: int) -> str:
        return f"{count} ({count / n:.0%})"

    sources = [f"{share(report.heights_from_tag)} from height tags",
               f"{share(report.heights_from_levels)} from building:levels",
               f"{share(report.heights_from_default)} the default {default:g} m"]
    if report.heights_from_geometry:
        sources = [f"{share(report.heights_from_geometry)} measured on the mesh"] + (
            sources if report.heights_from_tag + report.heights_from_levels
            + report.heights_from_default else [])
    return (f"imported {report.buildings} buildings from {report.source} "
            f"({report.features} features, {city.area_km2:.2f} km2 bounds, heights "
            f"{city.heights_m.min():.1f}-{city.heights_m.max():.1f} m); heights: "
            + ", ".join(sources)
            + f"; footprints: {report.repaired} repaired, dropped {report.dropped_invalid} "
              f"invalid, {report.dropped_small} small, {report.dropped_duplicate} duplicate")
