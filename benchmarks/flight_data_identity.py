"""Whether two versions of mctp build the same sparse flight data (issue 11's speed-ups).

Run it on one version with ``--save``, then on the other with ``--compare`` the same
file: it builds the sparse flight data (``nearest=20``, ``station_nearest=5``) of the
real-scale city with 200 tasks and 20 stations (seed 1) and of a paper-virtual city
with 130 tasks and 12 stations (seed 3), then builds 40 estimated legs of each on
demand, and saves or compares every matrix, every leg's samples and the search limits::

    PYTHONPATH=/path/to/main .venv/bin/python benchmarks/flight_data_identity.py \\
        --save /tmp/fd_main.npz
    .venv/bin/python benchmarks/flight_data_identity.py --compare /tmp/fd_main.npz

Prints one JSON line per scenario: the build time and, with ``--compare``, the largest
relative difference of each array (``identical``: all within 1e-9 and the same legs,
masks and estimate).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

ARRAYS = ("distance", "time", "route_time", "estimated", "pairs", "offsets", "t", "xyz",
          "picked", "on_demand_t", "on_demand_xyz", "on_demand_counts", "with_built_time",
          "with_built_distance", "source_limit", "target_limit")


def _scenarios() -> dict:
    from mctp.scenario.presets import paper_virtual, real_scale

    return {"real_scale_200_20": lambda: real_scale(seed=1, n_tasks=200, n_stations=20),
            "paper_virtual_130_12": lambda: paper_virtual(seed=3, n_tasks=130, n_stations=12)}


def fingerprint(scenario) -> tuple[dict, dict, float]:
    """The arrays and the estimate of the scenario's sparse flight data, and the build
    time (s)."""
    from mctp.pipeline.geometry import flight_data_for, network_for

    network = network_for(scenario)
    start = time.perf_counter()
    data = flight_data_for(scenario, network, nearest=20, station_nearest=5)
    seconds = time.perf_counter() - start
    pairs = data.built_pairs()  # sorted
    legs = [data.leg(k, j) for k, j in pairs]
    counts = np.array([len(leg.t_s) for leg in legs], dtype=np.int64)
    estimated = np.argwhere(data.estimated) if data.estimated is not None \
        else np.zeros((0, 2), np.int64)
    picked = estimated[np.random.default_rng(0).choice(len(estimated),
                                                       size=min(40, len(estimated)),
                                                       replace=False)]
    built = data.with_built([tuple(p) for p in picked])
    on_demand = [built.leg(k, j) for k, j in picked.tolist()]
    arrays = {"distance": data.distance_m, "time": data.time_s,
              "route_time": data.route_time_s,
              "estimated": np.zeros(data.time_s.shape, bool) if data.estimated is None
              else data.estimated,
              "pairs": np.array(pairs, dtype=np.int64).reshape(-1, 2),
              "offsets": np.r_[0, np.cumsum(counts)],
              "t": np.concatenate([leg.t_s for leg in legs]),
              "xyz": np.concatenate([leg.xyz_m for leg in legs]), "picked": picked,
              "on_demand_t": np.concatenate([leg.t_s for leg in on_demand]),
              "on_demand_xyz": np.concatenate([leg.xyz_m for leg in on_demand]),
              "on_demand_counts": np.array([len(leg.t_s) for leg in on_demand]),
              "with_built_time": built.time_s, "with_built_distance": built.distance_m,
              "source_limit": data.routes.source_limit_s,
              "target_limit": data.routes.target_limit_s}
    return arrays, data.estimate, seconds


def difference(a: np.ndarray, b: np.ndarray) -> float:
    """Largest relative difference (``inf``: shapes, masks or infinities differ)."""
    if a.shape != b.shape:
        return float("inf")
    if a.dtype == bool or a.dtype.kind in "iu":
        return 0.0 if np.array_equal(a, b) else float("inf")
    finite = np.isfinite(a)
    if not np.array_equal(finite, np.isfinite(b)) or not np.array_equal(a[~finite],
                                                                        b[~finite]):
        return float("inf")
    if not finite.any():
        return 0.0
    return float((np.abs(a[finite] - b[finite])
                  / np.maximum(np.abs(a[finite]), 1.0)).max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    group = parser.add_mutually_exclusive_group(required=True)
    group.add_argument("--save", metavar="FILE.npz")
    group.add_argument("--compare", metavar="FILE.npz")
    args = parser.parse_args()
    saved = np.load(args.compare, allow_pickle=True) if args.compare else None
    store = {}
    for name, make in _scenarios().items():
        arrays, estimate, seconds = fingerprint(make())
        row = {"scenario": name, "flight_data_s": round(seconds, 2),
               "legs": int(len(arrays["pairs"]))}
        if saved is None:
            store |= {f"{name}/{key}": value for key, value in arrays.items()}
            store[f"{name}/estimate"] = np.array(json.dumps(estimate))
        else:
            diffs = {key: difference(saved[f"{name}/{key}"], arrays[key]) for key in ARRAYS}
            same_estimate = json.loads(str(saved[f"{name}/estimate"])) == estimate
            row |= {"max_rel_diff": diffs, "same_estimate": same_estimate,
                    "identical": same_estimate and max(diffs.values()) <= 1e-9}
        print(json.dumps(row), flush=True)
    if saved is None:
        np.savez(args.save, **store)


if __name__ == "__main__":
    main()
