"""Conflict figures: time to compute every forbidden set of a plan, against brute force.

Prints one JSON document. Two plans:

* ``paper-virtual``: 10 drones, 50 tasks (the preset's 10 stations and 50 tasks);
* ``real-scale``: 100 drones, 1,000 tasks (``real_scale(seed=7, n_tasks=1000,
  n_stations=100)``).

A plan splits the tasks into one route per station by nearest-neighbour chains (the
drones take turns to add the task nearest to where they are, by route time) and each
route returns to its station. Legs are consecutive stops; the leg pairs are all pairs of
legs of different drones (each unordered pair once: the set of the reverse pair is the
reverse set). Reported per plan: the setup times (scenario, network, legs) apart from
the conflict times; the time for all exact forbidden sets (sphere and cylinder); brute
force on a seeded subset of pairs whose boxes overlap (both legs sampled every 0.01 s,
every sample pair compared) as a speed ratio and the largest interval-end difference;
and the paper's 10 s grid against the exact sets (:func:`compare_grid_to_exact`).

Building the real-scale scenario (p-median over 1,500 sites) takes about 20 min, so it
and its network are cached under ``--cache-dir`` (default ``~/.cache/mctp/benchmarks``;
``--no-cache`` rebuilds). Its legs are routed one by one on demand (``FlightData.lazy``
would route all 1.2 million terminal pairs first, several minutes; ``--lazy-all`` does
that instead). Usage::

    .venv/bin/python benchmarks/conflicts.py [--only paper-virtual|real-scale]
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path

import numpy as np


def nearest_neighbour_routes(time_s: np.ndarray, n_stations: int) -> list[list[int]]:
    """One route per station: turn by turn, each drone adds the task nearest in time."""
    routes = [[k] for k in range(n_stations)]
    left = np.ones(time_s.shape[0], dtype=bool)
    left[:n_stations] = False
    while left.any():
        for route in routes:
            if not left.any():
                break
            row = np.where(left, time_s[route[-1]], np.inf)
            nearest = int(np.argmin(row))
            route.append(nearest)
            left[nearest] = False
    for route in routes:
        route.append(route[0])
    return routes


def plan_leg_pairs(routes: list[list[int]]) -> tuple[list[tuple[int, int]], list[tuple]]:
    """The plan's legs ``(k, j)`` and all pairs of legs of different drones."""
    legs = [(drone, (route[i], route[i + 1])) for drone, route in enumerate(routes)
            for i in range(len(route) - 1)]
    pairs = [(legs[p][1], legs[q][1]) for p in range(len(legs)) for q in range(p + 1, len(legs))
             if legs[p][0] != legs[q][0]]
    return [leg for _, leg in legs], pairs


def brute_force_offsets(a, b, rules, step_s: float = 0.01) -> np.ndarray:
    """Forbidden offsets by sampling both legs every ``step_s`` and comparing all pairs."""
    pa = a.position_at(a.start_s + step_s * np.arange(int(a.duration_s / step_s) + 1))
    pb = b.position_at(b.start_s + step_s * np.arange(int(b.duration_s / step_s) + 1))
    found = []
    rows = max(1, (1 << 22) // pb.shape[0])
    for first in range(0, pa.shape[0], rows):
        delta = pa[first:first + rows, None, :] - pb[None, :, :]
        if rules.shape == "cylinder":
            near = ((delta[..., 0] ** 2 + delta[..., 1] ** 2 <= rules.separation_m ** 2)
                    & (np.abs(delta[..., 2]) <= rules.vertical_separation_m))
        else:
            near = (delta ** 2).sum(axis=-1) <= rules.separation_m ** 2
        i, j = np.nonzero(near)
        found.append(i + first - j)
    steps = np.unique(np.concatenate(found))
    if steps.size == 0:
        return np.zeros((0, 2))
    breaks = np.flatnonzero(np.diff(steps) > 1)
    starts = np.r_[steps[0], steps[breaks + 1]]
    ends = np.r_[steps[breaks], steps[-1]]
    return np.column_stack((starts, ends)) * step_s + (a.start_s - b.start_s)


def _end_difference(exact: np.ndarray, brute: np.ndarray) -> float:
    """Largest distance from an interval end of one set to the nearest end of the other."""
    if exact.shape[0] == 0 and brute.shape[0] == 0:
        return 0.0
    if exact.shape[0] == 0 or brute.shape[0] == 0:
        return float("inf")
    e, g = exact.ravel(), brute.ravel()
    return float(max(np.abs(e[:, None] - g[None, :]).min(axis=1).max(),
                     np.abs(g[:, None] - e[None, :]).min(axis=1).max()))


def measure(name: str, legs, pairs, trajectories, rules_list, brute_pairs: int,
            seed: int) -> dict:
    """Time the exact sets of all pairs, brute force on a subset, and the grid."""
    from mctp.geometry.conflicts.exact import SegmentTable, forbidden_offsets_indexed
    from mctp.geometry.conflicts.offsets import compare_grid_to_exact, forbidden_offsets_many

    out: dict = {"legs": len(legs), "leg_pairs": len(pairs),
                 "segments": int(sum(t.t_s.shape[0] - 1 for t in trajectories.values()))}
    start = time.perf_counter()  # load the compiled interval merge before timing
    first = next(iter(trajectories.values()))
    forbidden_offsets_many([(first, first)], rules_list[0])
    out["warm_up_s"] = round(time.perf_counter() - start, 3)
    for rules in rules_list:
        start = time.perf_counter()
        number = {key: k for k, key in enumerate(trajectories)}
        tables = [SegmentTable.from_trajectory(t) for t in trajectories.values()]
        index_a = np.array([number[a] for a, _ in pairs])
        index_b = np.array([number[b] for _, b in pairs])
        sets = forbidden_offsets_indexed(tables, index_a, index_b, rules)
        elapsed = time.perf_counter() - start
        out[f"exact_{rules.shape}"] = {
            "seconds": round(elapsed, 3),
            "pairs_in_conflict": int(sum(s.shape[0] > 0 for s in sets)),
            "intervals": int(sum(s.shape[0] for s in sets))}
    rules = rules_list[0]
    rng = np.random.default_rng(seed)
    boxes = {k: (t.xyz_m.min(0) - rules.separation_m, t.xyz_m.max(0) + rules.separation_m)
             for k, t in trajectories.items()}
    close = [p for p in pairs if ((boxes[p[0]][0] <= boxes[p[1]][1])
                                  & (boxes[p[1]][0] <= boxes[p[0]][1])).all()]
    subset = [close[i] for i in rng.choice(len(close), min(brute_pairs, len(close)),
                                           replace=False)]
    trajectory_pairs = [(trajectories[a], trajectories[b]) for a, b in subset]
    start = time.perf_counter()
    exact = forbidden_offsets_many(trajectory_pairs, rules)
    exact_s = time.perf_counter() - start
    start = time.perf_counter()
    brute = [brute_force_offsets(a, b, rules) for a, b in trajectory_pairs]
    brute_s = time.perf_counter() - start
    differences = [_end_difference(e, g) for e, g in zip(exact, brute, strict=True)]
    out["brute_force"] = {
        "pairs": len(subset), "step_s": 0.01, "pairs_in_conflict":
            int(sum(e.shape[0] > 0 for e in exact)),
        "exact_s": round(exact_s, 4), "brute_s": round(brute_s, 3),
        "speed_ratio": round(brute_s / exact_s, 1) if exact_s > 0 else None,
        "brute_s_for_all_pairs_estimate": round(brute_s / max(len(subset), 1) * len(close), 1),
        "max_end_difference_s": round(max(differences, default=0.0), 4)}
    grid_rules = type(rules)(separation_m=rules.separation_m, dt_s=10.0, mode="grid")
    start = time.perf_counter()
    comparison = compare_grid_to_exact([(trajectories[a], trajectories[b]) for a, b in close],
                                       grid_rules)
    out["grid_vs_exact"] = {**comparison.to_json(), "pairs_with_boxes_within_separation":
                            len(close), "seconds": round(time.perf_counter() - start, 2)}
    return {"case": name, **out}


def paper_virtual_case(brute_pairs: int) -> dict:
    """10 drones, 50 tasks on paper-virtual."""
    from mctp.pipeline.geometry import flight_data_for, network_for
    from mctp.scenario.definition import ConflictRules
    from mctp.scenario.presets import paper_virtual

    setup = {}
    start = time.perf_counter()
    scenario = paper_virtual()
    setup["scenario_s"] = round(time.perf_counter() - start, 2)
    start = time.perf_counter()
    network = network_for(scenario)
    setup["network_s"] = round(time.perf_counter() - start, 2)
    data = flight_data_for(scenario, network)
    setup["flight_data_s"] = round(data.compute_s, 2)
    routes = nearest_neighbour_routes(data.time_s, len(scenario.stations))
    legs, pairs = plan_leg_pairs(routes)
    trajectories = {leg: data.leg(*leg) for leg in legs}
    rules = [ConflictRules(), ConflictRules(shape="cylinder")]
    result = measure("paper-virtual", legs, pairs, trajectories, rules, brute_pairs, seed=1)
    return {**result, "drones": len(routes), "tasks": len(scenario.tasks), "setup": setup}


def _real_scale_scenario(cache_dir: Path | None) -> tuple:
    """The real-scale scenario and network, from the cache when there."""
    from mctp.geometry.network.control_network import ControlNetwork
    from mctp.pipeline.geometry import network_for
    from mctp.scenario.definition import load_scenario, save_scenario
    from mctp.scenario.presets import real_scale

    setup: dict = {}
    scenario_file = cache_dir / "real-scale-1000" / "scenario.toml" if cache_dir else None
    network_file = cache_dir / "real-scale-1000" / "network.npz" if cache_dir else None
    notes = cache_dir / "real-scale-1000" / "build.json" if cache_dir else None
    if scenario_file is not None and scenario_file.exists() and network_file.exists():
        start = time.perf_counter()
        scenario = load_scenario(scenario_file)
        network = ControlNetwork.load(network_file)
        setup["loaded_from_cache_s"] = round(time.perf_counter() - start, 2)
        setup.update(json.loads(notes.read_text()))
        return scenario, network, setup
    start = time.perf_counter()
    scenario = real_scale(seed=7, n_tasks=1000, n_stations=100)
    setup["scenario_s"] = round(time.perf_counter() - start, 1)
    start = time.perf_counter()
    network = network_for(scenario)
    setup["network_s"] = round(time.perf_counter() - start, 1)
    if scenario_file is not None:
        save_scenario(scenario, scenario_file)
        network.save(network_file)
        notes.write_text(json.dumps(setup))
    return scenario, network, setup


def real_scale_case(brute_pairs: int, cache_dir: Path | None, lazy_all: bool) -> dict:
    """100 drones, 1,000 tasks on the real-city-scale preset."""
    from mctp.geometry.flight.kinematics import KinematicLimits
    from mctp.geometry.legs.flight_data import FlightData
    from mctp.geometry.routes.routing import RouteTable
    from mctp.pipeline.geometry import lazy_flight_data_for
    from mctp.scenario.definition import ConflictRules

    scenario, network, setup = _real_scale_scenario(cache_dir)
    start = time.perf_counter()
    if lazy_all:
        data = lazy_flight_data_for(scenario, network)
    else:  # FlightData with its matrices from the route table: legs routed when asked
        routes_table = RouteTable.compute(network)
        route_time = np.array(routes_table.terminal_time_s)
        xyz = np.array([t.xyz for t in scenario.terminals])
        straight = np.linalg.norm(xyz[:, None, :] - xyz[None, :, :], axis=2)
        data = FlightData(scenario.terminal_ids, straight, route_time, route_time,
                          routes_table, scenario.city, KinematicLimits.from_uav(scenario.uav))
    setup["flight_data_lazy_s"] = round(time.perf_counter() - start, 1)
    routes = nearest_neighbour_routes(np.array(data.time_s), len(scenario.stations))
    legs, pairs = plan_leg_pairs(routes)
    start = time.perf_counter()
    trajectories = {leg: data.leg(*leg) for leg in legs}
    setup["legs_s"] = round(time.perf_counter() - start, 1)
    rules = [ConflictRules(), ConflictRules(shape="cylinder")]
    result = measure("real-scale", legs, pairs, trajectories, rules, brute_pairs, seed=1)
    return {**result, "drones": len(routes), "tasks": len(scenario.tasks), "setup": setup,
            "legs_from": "FlightData.lazy" if lazy_all else "route table, legs on demand"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=("paper-virtual", "real-scale"))
    parser.add_argument("--brute-pairs", type=int, default=30)
    parser.add_argument("--cache-dir", type=Path,
                        default=Path.home() / ".cache" / "mctp" / "benchmarks")
    parser.add_argument("--no-cache", action="store_true")
    parser.add_argument("--lazy-all", action="store_true")
    args = parser.parse_args()
    results = []
    if args.only in (None, "paper-virtual"):
        results.append(paper_virtual_case(args.brute_pairs))
    if args.only in (None, "real-scale"):
        cache = None if args.no_cache else args.cache_dir
        results.append(real_scale_case(max(args.brute_pairs // 2, 1), cache, args.lazy_all))
    print(json.dumps({"machine": {"cores": os.cpu_count(), "python": platform.python_version(),
                                  "processor": platform.machine()},
                      "targets_s": {"paper-virtual": 1.0, "real-scale": 30.0},
                      "results": results}, indent=1))


if __name__ == "__main__":
    main()
