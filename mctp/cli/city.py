"""``mctp city generate`` and ``mctp city import``."""

from __future__ import annotations

import argparse

from mctp.cli.output import console
from mctp.cli.parser import add_group


def register(sub) -> None:
    """Add the ``city`` commands to the ``mctp`` parser's ``sub``."""
    city = add_group(sub, "city", "generate or import a city")
    p = city.add_parser("generate", help="a seeded preset city")
    p.add_argument("--preset", choices=("virtual", "real-scale"), default="virtual")
    p.add_argument("--seed", type=int, default=7)
    p.add_argument("-o", "--output", required=True, help="CITY.geojson")
    p.set_defaults(func=cmd_city_generate)
    p = city.add_parser("import", help="import .osm.pbf, .geojson or .obj/.stl/.glb")
    p.add_argument("file")
    p.add_argument("-o", "--output", required=True, help="CITY.geojson")
    p.add_argument("--default-height", type=float, default=None,
                   help="height (m) of buildings without height data")
    p.set_defaults(func=cmd_city_import)


def cmd_city_generate(args: argparse.Namespace) -> int:
    """Write a seeded preset city."""
    from mctp.geometry.city.presets import city_preset

    city = city_preset(args.preset, seed=args.seed)
    city.save(args.output)
    console().print(f"{args.preset} city: {len(city)} buildings over {city.area_km2:.2f} km2, "
                    f"heights {city.heights_m.min():.1f}-{city.heights_m.max():.1f} m "
                    f"-> {args.output}")
    return 0


def cmd_city_import(args: argparse.Namespace) -> int:
    """Import a city from OSM, GeoJSON or a mesh."""
    from mctp.geometry.city.importers import import_city_with_report
    from mctp.geometry.city.importers.summary import import_summary

    kwargs = {} if args.default_height is None else {"default_height_m": args.default_height}
    city, report = import_city_with_report(args.file, **kwargs)
    city.save(args.output)
    where = ("unreferenced (local metres)" if city.georef is None else
             "local (0, 0) at lon {:.6f}, lat {:.6f}".format(*city.georef.origin))
    console().print(import_summary(city, report, kwargs.get("default_height_m"))
                    + f"; {where} -> {args.output}", highlight=False, soft_wrap=True)
    return 0
