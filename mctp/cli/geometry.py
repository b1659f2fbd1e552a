"""``mctp network build``, ``mctp route`` and ``mctp flight-data``: the geometry layer."""

from __future__ import annotations

import argparse
import json

from mctp.cli.guards import add_no_cache, add_strict
from mctp.cli.output import console, dump_json
from mctp.cli.parser import add_group, add_sparse_sizes, with_sparse_sizes
from mctp.errors import InputError


def register(sub) -> None:
    """Add the geometry commands to the ``mctp`` parser's ``sub``."""
    net = add_group(sub, "network", "the control network")
    p = net.add_parser("build", help="build a scenario's control network")
    p.add_argument("scenario")
    p.add_argument("-o", "--output", help="NET.npz")
    p.add_argument("--json", action="store_true", help='print {"nodes", "links", "build_s"}')
    add_strict(p)
    p.set_defaults(func=cmd_network_build)

    p = sub.add_parser("route", help="the shortest-time route and trajectory between terminals")
    p.add_argument("scenario")
    p.add_argument("--from", dest="source", required=True, help="terminal id")
    p.add_argument("--to", dest="target", required=True, help="terminal id")
    p.add_argument("--network", help="a NET.npz built for this scenario (else built now)")
    p.add_argument("-o", "--output", help="write the trajectory JSON here")
    p.add_argument("--json", action="store_true")
    add_no_cache(p)
    add_strict(p)
    p.set_defaults(func=cmd_route)

    p = sub.add_parser("flight-data", help="distance and time matrices of a scenario")
    p.add_argument("scenario")
    p.add_argument("-o", "--output", help="write the matrices as .npz")
    p.add_argument("--json", action="store_true")
    add_no_cache(p)
    add_sparse_sizes(p)
    add_strict(p)
    p.set_defaults(func=cmd_flight_data)


def cmd_network_build(args: argparse.Namespace) -> int:
    """Build (or load from the cache) a scenario's control network."""
    from mctp.pipeline.geometry import network_for
    from mctp.scenario.definition import load_scenario

    scenario = load_scenario(args.scenario)
    network = network_for(scenario, progress=not args.json)
    if args.output:
        network.save(args.output)
    if args.json:
        dump_json({"nodes": network.n_nodes, "links": network.n_links,
                   "build_s": round(network.build_s, 3)})
    else:
        console().print(f"network: {network.n_nodes} nodes, {network.n_links} links, "
                        f"built in {network.build_s:.2f} s"
                        + (f" -> {args.output}" if args.output else ""))
    return 0


def cmd_route(args: argparse.Namespace) -> int:
    """One leg: its route and smoothed time-optimal trajectory (the flight data's own)."""
    import numpy as np

    from mctp.errors import closest_hint
    from mctp.geometry.network.control_network import ControlNetwork
    from mctp.pipeline.geometry import lazy_flight_data_for, network_for
    from mctp.scenario.definition import load_scenario

    scenario = load_scenario(args.scenario)
    ids = scenario.terminal_ids
    for flag, ident in (("--from", args.source), ("--to", args.target)):
        if ident not in ids:
            raise InputError(f"{flag}: unknown terminal '{ident}' in {scenario.source}"
                             + closest_hint(ident, ids))
    k, j = ids.index(args.source), ids.index(args.target)
    if not args.network and not args.no_cache:  # the on-disk geometry cache
        from mctp.geometry.routes.routing import best_route
        from mctp.pipeline.geometry import cached_flight_data_for

        data, _ = cached_flight_data_for(scenario, progress=not args.json)
        clear = data.city.prism_index(data.routes.network.margin_m)
        xyz, route_time = best_route(data.routes, k, j, clear.segments_clear, data.limits,
                                     data.refiner)
    else:
        network = ControlNetwork.load(args.network) if args.network else network_for(scenario)
        data = lazy_flight_data_for(scenario, network, pairs=[(k, j)])
        xyz, route_time = data.route_xyz(k, j), float(data.route_time_s[k, j])
    traj = data.leg(k, j)
    if args.json:
        dump_json({"time_s": round(traj.duration_s, 4), "length_m": round(traj.length_m, 4),
                   "route_time_s": round(route_time, 4),
                   "route_xyz_m": np.round(xyz, 3).tolist(), "trajectory": traj.to_json()})
    else:
        console().print(f"{args.source} -> {args.target}: {traj.duration_s:.2f} s, "
                        f"{traj.length_m:.1f} m flown ({len(xyz)} route points, "
                        f"speed-limit bound of the route {route_time:.2f} s)")
    if args.output:
        traj.save(args.output)
    return 0


def cmd_flight_data(args: argparse.Namespace) -> int:
    """Every leg of a scenario; a summary of the matrices."""
    from mctp.geometry.legs.flight_data import flight_summary
    from mctp.pipeline.geometry import cached_flight_data_for
    from mctp.scenario.definition import load_scenario

    scenario = with_sparse_sizes(load_scenario(args.scenario), args)
    data, _ = cached_flight_data_for(scenario, progress=not args.json, use_cache=not args.no_cache)
    summary = flight_summary(data)
    if args.output:
        import numpy as np

        np.savez_compressed(args.output, terminal_ids=np.array(data.terminal_ids),
                            distance_m=data.distance_m, time_s=data.time_s,
                            route_time_s=data.route_time_s)
    if args.json:
        dump_json(summary)
    else:
        console().print_json(json.dumps(summary))
    return 0
