"""City-scale figures: the real-scale city end to end at growing sizes (issue 11).

For each number of tasks (stations = tasks / 10) and seed, in a fresh process (so that
its peak resident memory is its own): the scenario (p-median stations), the control
network, the flight data (sparse, or dense with ``--dense-at``), the upper level
(``deap``) with the lower level (``highs``) and the final deconfliction, exactly as
``mctp solve --upper deap --lower highs`` runs them (geometry cache off). Prints one JSON
line per run, then one summary line with the fitted growth exponent of total time over
the sizes of the sparse runs, and at the ``--dense-at`` size the sparse/dense ratio of F
and of total time (mean over the seeds)::

    .venv/bin/python benchmarks/scale.py [--sizes 50 200 500 1000 2000] [--seeds 1 2 3]
        [--dense-at 200] [--param generations=50 ...] [--validate] [--loop-lower none]
        [--nearest K] [--station-nearest S]

``total_s`` is what ``mctp solve`` does with a scenario file: network, flight data (with
their stages ``routes_s`` and ``legs_s``), the solve (``upper_s`` with its lower-level
loop ``loop_s``, the final ``lower_s``) and writing the plan (``write_s``); making the
scenario is ``scenario_s`` apart. ``peak_rss_mb`` is the run's own peak resident memory,
``worker_peak_rss_mb`` the largest of its worker processes'. ``cpu_s`` (what ``total_s``
times) and ``flight_data_cpu_s`` are CPU seconds of the run and its worker
processes: on a shared machine they show the work where wall times show the load.
Sparse runs build the scenario's ``[flight_data]`` sizes unless ``--nearest`` /
``--station-nearest`` say otherwise.

Targets (2 cores): 1,000 / 100 <= 120 s and <= 4 GB; 200 / 20 <= 30 s; 2,000 / 200
<= 300 s; total time from 200 to 1,000 tasks <= 6x; at 200 tasks sparse F within 1% of
dense and >= 10x faster.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import resource
import time

from mctp.cli.parser import parse_params


def _run(n_tasks: int, seed: int, dense: bool, params: dict, validate_plan: bool,
         loop_lower: str | None, sizes: dict, queue) -> None:
    import tempfile
    from pathlib import Path

    from mctp.pipeline.bilevel import solve, solve_modules
    from mctp.pipeline.geometry import flight_data_for, network_for
    from mctp.scenario.presets import real_scale
    from mctp.solvers.registry import get_lower, get_upper
    from mctp.support.kernel_loading import load_later

    start = time.perf_counter()
    scenario = real_scale(seed=seed, n_tasks=n_tasks, n_stations=max(n_tasks // 10, 1))
    t1 = time.perf_counter()
    cpu1 = _cpu_s()
    # as mctp.pipeline.bilevel.solve does before it builds the geometry: the backends are loaded
    # and the search's kernels asked for (they load while the flight data's workers run)
    get_upper("deap").load()
    get_lower("highs").load()
    load_later(solve_modules("deap", loop_lower or "highs"))
    network = network_for(scenario)
    t2 = time.perf_counter()
    cpu2 = _cpu_s()
    data = flight_data_for(scenario, network, nearest=None if dense else sizes["nearest"],
                              station_nearest=sizes["station_nearest"])
    t3 = time.perf_counter()
    cpu3 = _cpu_s()
    schedule = solve(scenario, upper="deap", lower="highs", seed=seed, params=params or None,
                     flight_data=data, loop_lower=loop_lower)
    t4 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        schedule.save(Path(tmp) / "plan.json")
    t5 = time.perf_counter()
    cpu5 = _cpu_s()
    stats = schedule.stats
    upper = stats.get("upper", {})
    lower = stats.get("lower", {})
    row = {
        "tasks": n_tasks, "stations": len(scenario.stations), "seed": seed,
        "pipeline": "dense" if dense else "sparse", "nodes": network.n_nodes,
        "links": network.n_links, "scenario_s": round(t1 - start, 2),
        "network_s": round(t2 - t1, 2), "flight_data_s": round(t3 - t2, 2),
        **(data.stage_s or {}), "upper_s": upper.get("runtime_s"),
        "loop_s": stats.get("loop", {}).get("seconds"), "lower_s": lower.get("runtime_s"),
        "solve_s": round(t4 - t3, 2), "write_s": round(t5 - t4, 2),
        "total_s": round(t5 - t1, 2), "flight_data_cpu_s": round(cpu3 - cpu2, 2),
        "cpu_s": round(cpu5 - cpu1, 2), "legs_built": stats.get("legs_built"),
        "final_legs_estimated": stats.get("final_legs_estimated"),
        "estimate": data.estimate, **schedule.objective,
        "conflicts": schedule.conflicts, "lower_gap": lower.get("gap"),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
        "worker_peak_rss_mb": round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
                                    / 1024, 1),
    }
    if validate_plan:
        from mctp.plans.validate import validate

        t6 = time.perf_counter()
        report = validate(scenario, schedule)
        row.update(violations=len(report.violations), validate_s=round(
            time.perf_counter() - t6, 2))
    queue.put(row)


def _cpu_s() -> float:
    """CPU seconds of this process and its finished workers (user + system)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


def _fresh(*args) -> dict:
    queue = mp.get_context("fork").Queue()
    proc = mp.get_context("fork").Process(target=_run, args=(*args, queue))
    proc.start()
    row = queue.get()
    proc.join()
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[50, 200, 500, 1000, 2000])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1])
    parser.add_argument("--dense-at", type=int, default=None,
                        help="also run the dense pipeline at this size (e.g. 200)")
    parser.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                        help="GA parameter, e.g. generations=50")
    parser.add_argument("--validate", action="store_true", help="validate every plan")
    parser.add_argument("--nearest", type=int, default=None,
                        help="sparse runs: nearest terminals whose legs are built "
                             "(default: the scenario's [flight_data] nearest)")
    parser.add_argument("--station-nearest", type=int, default=None,
                        help="sparse runs: nearest stations whose legs each task has built "
                             "(default: the scenario's)")
    parser.add_argument("--loop-lower", default=None,
                        help="lower backend inside the GA (default: highs; none: final only)")
    args = parser.parse_args()
    params = parse_params(args.param)  # JSON values, else strings (as `mctp solve`)
    sizes = {"nearest": "auto" if args.nearest is None else args.nearest,
             "station_nearest": "auto" if args.station_nearest is None
             else args.station_nearest}
    rows = []
    for n in args.sizes:
        for seed in args.seeds:
            row = _fresh(n, seed, False, params, args.validate, args.loop_lower, sizes)
            row["load_avg"] = os.getloadavg()[0]
            print(json.dumps(row), flush=True)
            rows.append(row)
        if args.dense_at == n:
            for seed in args.seeds:
                row = _fresh(n, seed, True, params, args.validate, args.loop_lower, sizes)
                row["load_avg"] = os.getloadavg()[0]
                print(json.dumps(row), flush=True)
                rows.append(row)
    summary: dict = {"summary": True}
    sparse = [r for r in rows if r["pipeline"] == "sparse"]
    sizes = sorted({r["tasks"] for r in sparse})
    if len(sizes) >= 2:
        import numpy as np

        mean_t = [np.mean([r["total_s"] for r in sparse if r["tasks"] == n]) for n in sizes]
        summary["growth_exponent"] = round(float(np.polyfit(np.log(sizes), np.log(mean_t),
                                                            1)[0]), 3)
        summary["total_s_by_tasks"] = dict(zip(map(str, sizes), map(float, mean_t),
                                               strict=True))
    if args.dense_at is not None:
        dense = [r for r in rows if r["pipeline"] == "dense"]
        same = [r for r in sparse if r["tasks"] == args.dense_at]
        if dense and same:
            def mean(rs, key):
                return sum(r[key] for r in rs) / len(rs)

            summary.update(dense_at=args.dense_at,
                           F_sparse_over_dense=round(mean(same, "F") / mean(dense, "F"), 5),
                           dense_over_sparse_time=round(mean(dense, "total_s")
                                                        / mean(same, "total_s"), 2))
    print(json.dumps(summary), flush=True)


if __name__ == "__main__":
    main()
