"""Geometry figures: network size and build time, flight-data time, peak memory.

Prints one JSON document. Each case runs in a fresh process so that its peak resident
memory (``ru_maxrss``) is its own. Usage::

    .venv/bin/python benchmarks/geometry.py [--quality] [--scaling]

``--quality`` adds route quality on paper-virtual against a 4x denser reference network
(ratios of route times, base over reference, over all 3,540 terminal pairs; issue 2 asks
for every pair within 2%);
``--scaling`` adds network build time against the number of buildings.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing as mp
import os
import platform
import resource
import time


def _case(name: str, queue) -> None:
    import numpy as np

    from mctp.pipeline.geometry import flight_data_for, network_for
    from mctp.scenario.presets import paper_virtual, real_scale

    t0 = time.perf_counter()
    scenario = paper_virtual() if name == "paper-virtual" else real_scale()
    scenario_s = time.perf_counter() - t0
    network = network_for(scenario)
    data = flight_data_for(scenario, network)
    off = ~np.eye(data.n_terminals, dtype=bool)
    queue.put({
        "case": name, "buildings": len(scenario.city), "area_km2": round(scenario.city.area_km2, 2),
        "terminals": data.n_terminals, "nodes": network.n_nodes, "links": network.n_links,
        "scenario_s": round(scenario_s, 3), "network_build_s": round(network.build_s, 3),
        "flight_data_s": round(data.compute_s, 3), "legs": int(off.sum()),
        "leg_time_over_route_bound_mean": round(float(
            (data.time_s[off] / data.route_time_s[off]).mean()), 4),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    })


def _quality(queue) -> None:
    import numpy as np

    from mctp.geometry.network.control_network import denser_settings, merge_networks
    from mctp.pipeline.geometry import lazy_flight_data_for, network_for
    from mctp.scenario.presets import paper_virtual

    scenario = paper_virtual()
    base = network_for(scenario)
    dense_scenario = dataclasses.replace(scenario, network=denser_settings(scenario.network))
    dense = merge_networks(base, network_for(dense_scenario))
    tb = lazy_flight_data_for(scenario, base).route_time_s
    td = np.minimum(lazy_flight_data_for(scenario, dense).route_time_s, tb)
    off = ~np.eye(len(tb), dtype=bool)
    ratio = tb[off] / td[off]
    full = np.where(off, tb / np.where(off, td, 1.0), 0.0)
    worst = np.unravel_index(np.argmax(full), full.shape)
    queue.put({"case": "route-quality", "base_nodes": base.n_nodes, "base_links": base.n_links,
               "dense_nodes": dense.n_nodes, "dense_links": dense.n_links,
               "dense_build_s": round(dense.build_s, 2), "pairs": int(off.sum()),
               "ratio_mean": round(float(ratio.mean()), 5),
               "ratio_p95": round(float(np.percentile(ratio, 95)), 5),
               "ratio_p99": round(float(np.percentile(ratio, 99)), 5),
               "ratio_max": round(float(ratio.max()), 5),
               "share_within_2pct": round(float((ratio <= 1.02).mean()), 5),
               "pairs_over_2pct": int((ratio > 1.02).sum()),
               "worst_pair": [scenario.terminal_ids[k] for k in worst],
               "base_route_s": round(lazy_flight_data_for(scenario, base).compute_s, 3)})


def _scaling(queue) -> None:
    import numpy as np

    from mctp.geometry.city.presets import real_scale_city
    from mctp.geometry.flight.kinematics import KinematicLimits
    from mctp.geometry.network.control_network import build_network
    from mctp.scenario.definition import NetworkSettings, UavModel
    from mctp.scenario.presets import free_space_points

    settings = NetworkSettings(layer_step_m=20.0, edge_spacing_m=0.0, neighbours=24,
                               terminal_neighbours=120, radius_m=300.0)
    rows = []
    for n in (250, 500, 1000, 1500):
        side = 4000.0 * (n / 1500) ** 0.5
        city = real_scale_city(seed=7, n_buildings=n, width_m=side, depth_m=side * 0.75)
        rng = np.random.default_rng(1)
        terms = free_space_points(city, 25, rng, 15.0, np.array([40.0, 50.0]), 30.0)
        net = build_network(city, terms, [f"t{k}" for k in range(25)],
                            KinematicLimits.from_uav(UavModel()), settings)
        rows.append({"buildings": n, "nodes": net.n_nodes, "links": net.n_links,
                     "build_s": round(net.build_s, 2)})
    queue.put({"case": "build-scaling", "rows": rows})


def _in_fresh_process(target, *args) -> dict:
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    proc = ctx.Process(target=target, args=(*args, queue))
    proc.start()
    result = queue.get()
    proc.join()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quality", action="store_true")
    parser.add_argument("--scaling", action="store_true")
    args = parser.parse_args()
    results = [_in_fresh_process(_case, name) for name in ("paper-virtual", "real-scale")]
    if args.quality:
        results.append(_in_fresh_process(_quality))
    if args.scaling:
        results.append(_in_fresh_process(_scaling))
    print(json.dumps({"machine": {"cores": os.cpu_count(), "python": platform.python_version(),
                                  "processor": platform.machine()},
                      "results": results}, indent=2))


if __name__ == "__main__":
    main()
