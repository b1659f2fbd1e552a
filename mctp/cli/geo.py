"""The ``mctp scenario build``, ``mctp export`` and ``mctp intents check`` commands.

:func:`register` adds ``export`` and ``intents`` (listed in
:data:`mctp.cli.COMMAND_MODULES`); :func:`register_scenario_build` adds ``build`` to the
``scenario`` group (called by :mod:`mctp.cli.scenario`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from mctp.cli.guards import add_force, add_strict
from mctp.cli.output import console
from mctp.cli.parser import add_group
from mctp.errors import InputError


def register_scenario_build(scenario_sub) -> None:
    """Add ``build`` to the ``scenario`` group's subparsers ``scenario_sub``."""
    p = scenario_sub.add_parser(
        "build", help="a scenario from a city and task (and station) points",
        description="mctp scenario build --city CITY.geojson --tasks TASKS.csv|TASKS.geojson "
                    "[--stations STATIONS.csv | --p-median K] -o SCENARIO.toml. CSV columns "
                    "id, lon, lat, height_m[, work_s] (degrees, metres above ground) or id, "
                    "x, y, z[, work_s] (local metres); GeoJSON Points with those properties.")
    p.add_argument("--city", required=True, help="CITY.geojson (mctp city import/generate)")
    p.add_argument("--tasks", help="TASKS.csv or TASKS.geojson")
    p.add_argument("--random-tasks", type=int, metavar="N",
                   help="instead of --tasks: N seeded random tasks in free space")
    p.add_argument("--seed", type=int, default=7, help="seed of --random-tasks")
    p.add_argument("--stations", help="STATIONS.csv or STATIONS.geojson (else p-median)")
    p.add_argument("--p-median", type=int, metavar="K",
                   help="choose K stations among the rooftops (default: one per 5 tasks)")
    p.add_argument("--work-s", type=float, default=30.0,
                   help="work time (s) of tasks without work_s (default 30)")
    p.add_argument("--uav", action="append", metavar="KEY=VALUE",
                   help="drone model field, e.g. endurance_s=1500 (repeatable)")
    p.add_argument("--name", help="scenario name (default: the output file's stem)")
    p.add_argument("-o", "--output", required=True, help="SCENARIO.toml")
    p.set_defaults(func=cmd_scenario_build)


def register(sub) -> None:
    """Add ``export`` and ``intents check`` to the ``mctp`` parser's ``sub``."""
    from mctp.export import EXPORT_FORMATS
    from mctp.export.f3548 import DEFAULT_MIN_VOLUME_S
    from mctp.export.geoplan import DEFAULT_START

    p = sub.add_parser(
        "export", help="a plan as GeoJSON, KML, CZML, QGroundControl .plan or F3548 intents",
        description="mctp export PLAN.json --scenario SCENARIO.toml --format "
                    "geojson|kml|czml|qgc|f3548 -o OUT (qgc: OUT is a directory of "
                    "<drone id>.plan files)")
    p.add_argument("plan", help="PLAN.json (mctp.plan/1)")
    p.add_argument("--scenario", required=True, help="SCENARIO.toml the plan was made for")
    p.add_argument("--format", required=True, help=f"one of {', '.join(EXPORT_FORMATS)}")
    p.add_argument("-o", "--output", required=True, help="OUT file (OUT/ directory for qgc)")
    p.add_argument("--start", default=DEFAULT_START,
                   help=f"absolute time of the plan's t = 0, RFC 3339 (default {DEFAULT_START})")
    p.add_argument("--origin", metavar="LON,LAT",
                   help="place an unreferenced city's local (0, 0) at LON,LAT (degrees)")
    p.add_argument("--ground-m", type=float, default=None,
                   help="ground height above the WGS 84 ellipsoid (m) for absolute altitudes "
                        "(default: the city's, else 0)")
    p.add_argument("--min-volume-s", type=float, default=DEFAULT_MIN_VOLUME_S,
                   help=f"f3548: shortest volume the splitting makes (default "
                        f"{DEFAULT_MIN_VOLUME_S:g} s)")
    add_strict(p)
    add_force(p)
    p.set_defaults(func=cmd_export)

    intents = add_group(sub, "intents", "ASTM F3548 operational intents")
    p = intents.add_parser("check", help="test all pairs of drones' volumes for 4D "
                                         "intersection (strategic deconfliction)")
    p.add_argument("file", help="INTENTS.json (mctp export --format f3548)")
    p.add_argument("--json", action="store_true",
                   help='print {"volumes", "intersections", "uavs", "pairs"}')
    p.set_defaults(func=cmd_intents_check)


# ------------------------------------------------------------------ scenario build


def cmd_scenario_build(args: argparse.Namespace) -> int:
    """Build and write a scenario from a city and points."""
    import os

    from mctp.geometry.city.buildings import City
    from mctp.scenario.builder import build_scenario, parse_uav, random_tasks, read_points
    from mctp.scenario.definition import scenario_to_toml

    t_start = time.perf_counter()
    if (args.tasks is None) == (args.random_tasks is None):
        raise InputError("scenario build: give exactly one of --tasks FILE or "
                         "--random-tasks N")
    if args.stations is not None and args.p_median is not None:
        raise InputError("scenario build: give either --stations or --p-median, not both")
    uav = parse_uav(args.uav)
    city_path = Path(args.city)
    if city_path.suffix.lower() in (".pbf", ".obj", ".stl", ".glb", ".gltf", ".ply"):
        raise InputError(f"--city: {city_path.name} is not a city file; turn it into one "
                         f"first: mctp city import {city_path.name} -o CITY.geojson")
    city = City.load(city_path)
    if args.tasks is not None:
        tasks = read_points(args.tasks, city, "tasks", work_s=args.work_s)
    else:
        tasks = random_tasks(city, args.random_tasks, args.seed, args.work_s)
    stations = None if args.stations is None else read_points(args.stations, city,
                                                               "stations")
    out = Path(args.output)
    city_file = Path(os.path.relpath(city_path.resolve(), out.parent.resolve())).as_posix()
    scenario = build_scenario(city, tasks, stations=stations, p_median=args.p_median,
                              uav=uav, name=args.name or out.stem, city_file=city_file)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(scenario_to_toml(scenario), encoding="utf-8")
    how = "given" if stations is not None else "p-median"
    where = "unreferenced" if city.georef is None else "georeferenced"
    console().print(f"{scenario.name}: {len(scenario.tasks)} tasks, {len(scenario.stations)} "
                     f"stations ({how}) on {len(city)} buildings ({where}) in "
                     f"{time.perf_counter() - t_start:.2f} s -> {out}")
    return 0


# ------------------------------------------------------------------ export


def load_plan_for(scenario_path: str | Path, plan_path: str | Path, force: bool = False):
    """The scenario and the plan made for it: the one place an export loads a plan.

    The plan's scenario fingerprint must match (:func:`mctp.plans.plan_binding.load_plan_for`;
    ``force`` checks a plan made for another scenario anyway).
    """
    from mctp.plans.plan_binding import load_plan_for as load_bound_plan
    from mctp.scenario.definition import load_scenario

    scenario = load_scenario(scenario_path)
    return scenario, load_bound_plan(scenario, plan_path, force)


def cmd_export(args: argparse.Namespace) -> int:
    """Export a plan in one format."""
    import dataclasses

    from mctp.export import (
        EXPORTERS,
        check_format,
        export_georef,
        export_plan,
        geo_plan,
        parse_start,
    )
    from mctp.geometry.city.georeference import parse_origin

    t0 = time.perf_counter()
    fmt = check_format(args.format)
    start = parse_start(args.start)
    origin = None if args.origin is None else parse_origin(args.origin)
    scenario, schedule = load_plan_for(args.scenario, args.plan, args.force)
    georef = export_georef(scenario, schedule, origin)
    if args.ground_m is not None:
        georef = dataclasses.replace(georef, ground_m=args.ground_m)
    plan = geo_plan(scenario, schedule, georef, start)
    paths = export_plan(plan, fmt, args.output, min_duration_s=args.min_volume_s)
    target = (f"{args.output}/ ({len(paths)} .plan files)" if EXPORTERS[fmt].directory
              else args.output)
    console().print(f"{scenario.name}: {len(plan.tracks)} drones, {fmt} in "
                     f"{time.perf_counter() - t0:.2f} s -> {target}")
    return 0


# ------------------------------------------------------------------ intents check


def cmd_intents_check(args: argparse.Namespace) -> int:
    """Check an operational intents file; exit 1 when volumes intersect."""
    from mctp.export.intents_check import check_intents

    report = check_intents(args.file)
    if args.json:
        sys.stdout.write(json.dumps(report.to_json()) + "\n")
    else:
        for pair in report.pairs[:20]:
            sys.stdout.write(f"{pair['a']['uav']} volume {pair['a']['volume']} and "
                             f"{pair['b']['uav']} volume {pair['b']['volume']} intersect "
                             f"({pair['overlap_s']:g} s of overlap)\n")
        if len(report.pairs) > 20:
            sys.stdout.write(f"... and {len(report.pairs) - 20} more\n")
        sys.stdout.write(f"{report.volumes} volumes of {report.uavs} drones, "
                         f"{len(report.pairs)} intersecting pair(s)\n")
    return 0 if not report.pairs else 1
