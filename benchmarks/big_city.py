"""The large-city network (issue 11, item 8): Helsinki's OSM extract tiled N x N.

Builds pyrosm's Helsinki extract (489 buildings, imported as the ``helsinki`` preset
does) tiled ``--tiles`` x ``--tiles`` (8: 31,296 buildings, 145 km2; tiles offset by the
extract's width and height), a scenario on it with ``--tasks`` seeded random tasks and
``--stations`` p-median rooftop stations (as ``mctp scenario build --random-tasks N
--p-median K`` makes it, default network settings unless ``--preset-settings``), and its
control network with ``--detail-radius`` (``NetworkSettings.detail_radius_m``; 0: the
full network). Prints one JSON line::

    .venv/bin/python benchmarks/big_city.py [--tiles 8] [--tasks 200] [--stations 20]
        [--seed 1] [--detail-radius M] [--keep-scenario DIR] [--compare [--compare-legs]]
        [--solve] [--param K=V ...]

``network_s`` is the network's build alone (``network_for``); ``peak_rss_mb`` the
process's peak resident memory after it (the scenario is built first, in the same
process); ``load_avg`` the 1-minute load average before and after the build.

``--compare`` also builds the full network and compares route times (Dijkstra on link
times) on the pairs that sparse flight data builds legs for (each terminal's 40 nearest
by route time on the full network, each task's 5 nearest stations, both ways:
:func:`mctp.geometry.legs.sparse_legs.legs_to_build`), and on all pairs: the relative
difference ``reduced / full - 1`` at p50, p95 and max, and how many pairs are unchanged.
The reduced network is a subgraph of the full one, so no difference is negative. Run it
on a tiling small enough for the full network (2 or 3).

``--compare-legs`` (with ``--compare``) also builds the flight data on both networks and
compares the built legs' times (``leg_quality``; every leg up to 100 terminals).

``--solve`` then runs the scenario end to end as ``mctp solve --upper deap --lower
highs`` does (sparse flight data, the GA with ``--param`` settings, the final holds) and
adds its stage times, F and the validator's verdict.

Target (2 cores): 8 x 8, 200 tasks / 20 stations: network <= 90 s and <= 3 GB.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import resource
import time
from pathlib import Path


def tiled_scenario(tiles: int, n_tasks: int, n_stations: int, seed: int,
                   detail_radius_m: float, preset_settings: bool = False,
                   keep_dir: str | None = None):
    """The tiled Helsinki city and its scenario (random tasks, p-median stations).

    With ``keep_dir`` the scenario is read from ``keep_dir/<name>/scenario.toml`` when
    it is there and written there when not (the 8 x 8 scenario takes about two minutes
    to make, most of it the p-median choice over 31,000 roofs).
    """
    from mctp.scenario.definition import load_scenario, save_scenario

    name = f"helsinki-{tiles}x{tiles}-{n_tasks}-{n_stations}-seed{seed}" + \
        ("-preset" if preset_settings else "")
    path = Path(keep_dir) / name / "scenario.toml" if keep_dir else None
    if path is not None and path.exists():
        scenario = load_scenario(path, plausibility=False)
    else:
        scenario = _make_scenario(tiles, n_tasks, n_stations, seed, preset_settings, name)
        if path is not None:
            save_scenario(scenario, path)
    return dataclasses.replace(scenario, network=dataclasses.replace(
        scenario.network, detail_radius_m=detail_radius_m))


def _make_scenario(tiles: int, n_tasks: int, n_stations: int, seed: int,
                   preset_settings: bool, name: str):
    import pyrosm

    from mctp.geometry.city.importers import import_osm
    from mctp.geometry.city.tiling import tile_city
    from mctp.scenario.builder import build_scenario, random_tasks
    from mctp.scenario.definition import NetworkSettings

    city, _ = import_osm(Path(pyrosm.__file__).parent / "data" / "Helsinki.osm.pbf",
                         name="helsinki")
    big = tile_city(city, tiles, tiles)
    settings = NetworkSettings()
    if preset_settings:  # the helsinki preset's coarser network
        settings = dataclasses.replace(settings, layer_step_m=20.0, edge_spacing_m=0.0,
                                       neighbours=24, terminal_neighbours=120)
    tasks = random_tasks(big, n_tasks, seed, network=settings)
    return build_scenario(big, tasks, p_median=n_stations, network=settings, name=name)


def _rel_stats(reduced, full) -> dict:
    import numpy as np

    rel = np.where(np.isfinite(reduced), reduced / full - 1.0, np.inf)
    return {"pairs": int(len(rel)), "unchanged": int(np.sum(rel <= 1e-12)),
            "p50": float(np.quantile(rel, 0.5)), "p95": float(np.quantile(rel, 0.95)),
            "max": float(rel.max()), "min": float(rel.min())}


def compare_routes(scenario, reduced, full) -> dict:
    """Route times on the reduced vs the full network: the flight data's pairs, all pairs."""
    import numpy as np
    from scipy.sparse.csgraph import dijkstra

    from mctp.geometry.flight.kinematics import KinematicLimits
    from mctp.geometry.legs.sparse_legs import legs_to_build
    from mctp.geometry.routes.near_routes import straight_time_s

    t = full.n_terminals
    idx = np.arange(t)
    full_t = dijkstra(full.matrix(), indices=idx)[:, :t]
    red_t = dijkstra(reduced.matrix(), indices=idx)[:, :t]
    bound = straight_time_s(np.array([p.xyz for p in scenario.terminals]),
                            KinematicLimits.from_uav(scenario.uav))
    used, _ = legs_to_build(full_t, len(scenario.stations), 40, 5, calibration_legs=0)
    off = ~np.eye(t, dtype=bool) & np.isfinite(full_t)  # pairs the full network joins
    used &= off
    return {"used_pairs": _rel_stats(red_t[used], full_t[used]),
            "all_pairs": _rel_stats(red_t[off], full_t[off]),
            "full_over_straight_p50": float(np.median(full_t[off] / bound[off] - 1.0)),
            "not_joined_by_full": int(np.sum(~np.isfinite(full_t)) - 0),
            "lost": int(np.sum(off & ~np.isfinite(red_t)))}


def compare_legs(scenario, reduced, full) -> dict:
    """Built leg times (smoothed trajectories) on the reduced vs the full network."""
    import numpy as np

    from mctp.pipeline.geometry import flight_data_for

    full_scenario = dataclasses.replace(
        scenario, network=dataclasses.replace(scenario.network, detail_radius_m=0.0))
    red = flight_data_for(scenario, reduced)
    ref = flight_data_for(full_scenario, full)
    built = ~np.eye(len(ref.time_s), dtype=bool)
    for data in (red, ref):
        if data.estimated is not None:
            built &= ~data.estimated
    rel = red.time_s[built] / ref.time_s[built] - 1.0
    return {"legs": int(built.sum()), "unchanged": int(np.sum(np.abs(rel) < 1e-12)),
            "p50": float(np.median(rel)), "p95": float(np.quantile(rel, 0.95)),
            "max": float(rel.max()), "min": float(rel.min()),
            "over_0.1%": int(np.sum(rel > 1e-3)), "over_1%": int(np.sum(rel > 1e-2))}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tiles", type=int, default=8)
    parser.add_argument("--tasks", type=int, default=200)
    parser.add_argument("--stations", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--detail-radius", type=float, default=None,
                        help="NetworkSettings.detail_radius_m (default: the benchmark's "
                             "chosen value, LARGE_CITY_DETAIL_RADIUS_M)")
    parser.add_argument("--preset-settings", action="store_true",
                        help="the helsinki preset's network settings instead of the defaults")
    parser.add_argument("--keep-scenario", metavar="DIR", default=None,
                        help="read the scenario from DIR (or write it there)")
    parser.add_argument("--compare", action="store_true")
    parser.add_argument("--compare-legs", action="store_true")
    parser.add_argument("--solve", action="store_true")
    parser.add_argument("--param", action="append", default=[], metavar="KEY=VALUE")
    args = parser.parse_args()

    from mctp.geometry.network.control_network import LARGE_CITY_DETAIL_RADIUS_M
    from mctp.pipeline.geometry import network_for

    radius = LARGE_CITY_DETAIL_RADIUS_M if args.detail_radius is None else args.detail_radius
    start = time.perf_counter()
    scenario = tiled_scenario(args.tiles, args.tasks, args.stations, args.seed, radius,
                              args.preset_settings, args.keep_scenario)
    out = {"tiles": args.tiles, "buildings": len(scenario.city),
           "area_km2": round(scenario.city.area_km2, 1), "tasks": len(scenario.tasks),
           "stations": len(scenario.stations), "detail_radius_m": radius,
           "scenario_s": round(time.perf_counter() - start, 2)}
    load_before = os.getloadavg()
    t0 = time.perf_counter()
    network = network_for(scenario)
    out.update(network_s=round(time.perf_counter() - t0, 2), nodes=network.n_nodes,
               links=network.n_links,
               peak_rss_mb=round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
               load_avg=[round(load_before[0], 2), round(os.getloadavg()[0], 2)])
    if args.compare:
        full_scenario = dataclasses.replace(
            scenario, network=dataclasses.replace(scenario.network, detail_radius_m=0.0))
        t0 = time.perf_counter()
        full = network_for(full_scenario)
        out.update(full_network_s=round(time.perf_counter() - t0, 2), full_nodes=full.n_nodes,
                   full_links=full.n_links)
        out["quality"] = compare_routes(scenario, network, full)
        if args.compare_legs:
            out["leg_quality"] = compare_legs(scenario, network, full)
    if args.solve:
        out["solve"] = solve_end_to_end(scenario, network, args.seed, args.param)
    print(json.dumps(out), flush=True)


def solve_end_to_end(scenario, network, seed: int, param: list[str]) -> dict:
    """Flight data, the GA with the lower level, the final holds and the validator."""
    from mctp.cli.parser import parse_params
    from mctp.pipeline.bilevel import solve
    from mctp.pipeline.geometry import flight_data_for
    from mctp.plans.validate import validate

    t0 = time.perf_counter()
    data = flight_data_for(scenario, network)
    t1 = time.perf_counter()
    schedule = solve(scenario, upper="deap", lower="highs", seed=seed,
                     params=parse_params(param) or None, flight_data=data)
    t2 = time.perf_counter()
    report = validate(scenario, schedule)
    stats = schedule.stats
    return {"flight_data_s": round(t1 - t0, 2), **(data.stage_s or {}),
            "solve_s": round(t2 - t1, 2),
            "upper_s": stats.get("upper", {}).get("runtime_s"),
            "lower_s": stats.get("lower", {}).get("runtime_s"), **schedule.objective,
            "conflicts": schedule.conflicts, "violations": len(report.violations),
            "legs_built": stats.get("legs_built"),
            "final_legs_estimated": stats.get("final_legs_estimated"),
            "validate_s": round(time.perf_counter() - t2, 2),
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)}


if __name__ == "__main__":
    main()
