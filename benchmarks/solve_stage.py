"""The solve stage alone at city scale: ``solve_s`` and ``write_s`` of fresh processes.

Builds the real-scale scenario's network and sparse flight data once, then forks one
fresh process per run that does what ``benchmarks/scale.py`` times as ``solve_s`` and
``write_s``: :func:`mctp.pipeline.bilevel.solve` with ``--upper deap --lower highs`` on the given
flight data (its imports and numba cache loads included, as in a ``mctp solve``), then
writing the plan file. Prints one JSON line per run and a summary line with the medians
(wall and CPU seconds, this process's threads included) and the load average::

    .venv/bin/python benchmarks/solve_stage.py [--tasks 200] [--seed 1] [--runs 5]
        [--param generations=5 --param population=20] [--preset real-scale]

``plan_sha`` is the SHA-256 of the plan file without its ``stats`` (which hold run
times): two code versions that give the same ``plan_sha`` wrote the same plan, routes,
timings, trajectories and scores to the bit. Target (issue 11, 2 cores): at 200 tasks
with ``generations=5 population=20`` (``scale.py --param``), ``solve_s + write_s``
<= 0.55 s.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing as mp
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path

from mctp.cli.parser import parse_params


def _cpu_s() -> float:
    """CPU seconds of this process, all its threads (user + system)."""
    own = resource.getrusage(resource.RUSAGE_SELF)
    return own.ru_utime + own.ru_stime


def _run(scenario, data, seed: int, params: dict | None, queue) -> None:
    from mctp.pipeline.bilevel import solve

    t0, c0 = time.perf_counter(), _cpu_s()
    schedule = solve(scenario, upper="deap", lower="highs", seed=seed, params=params,
                     flight_data=data)
    t1, c1 = time.perf_counter(), _cpu_s()
    with tempfile.TemporaryDirectory() as tmp:
        path = schedule.save(Path(tmp) / "plan.json")
        t2, c2 = time.perf_counter(), _cpu_s()
        doc = json.loads(path.read_text(encoding="utf-8"))
    doc.pop("stats")
    queue.put({"solve_s": round(t1 - t0, 3), "write_s": round(t2 - t1, 3),
               "solve_cpu_s": round(c1 - c0, 3), "write_cpu_s": round(c2 - c1, 3),
               "upper_s": schedule.stats.get("upper_s"), "F": schedule.objective["F"],
               "conflicts": schedule.conflicts,
               "plan_sha": hashlib.sha256(json.dumps(doc, sort_keys=True).encode())
               .hexdigest()[:16], "load_avg": round(os.getloadavg()[0], 2)})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--preset", default="real-scale",
                        choices=("real-scale", "paper-virtual"))
    parser.add_argument("--tasks", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--param", action="append", default=[], metavar="KEY=VALUE",
                        help="GA parameter, e.g. generations=5 (default: the GA's own)")
    args = parser.parse_args()
    params = parse_params(args.param)  # JSON values, else strings (as `mctp solve`)

    from mctp.pipeline.geometry import flight_data_for, network_for
    from mctp.scenario.presets import paper_virtual, real_scale

    if args.preset == "paper-virtual":
        scenario = paper_virtual(seed=args.seed)
    else:
        scenario = real_scale(seed=args.seed, n_tasks=args.tasks,
                              n_stations=max(args.tasks // 10, 1))
    data = flight_data_for(scenario, network_for(scenario))
    context = mp.get_context("fork")
    rows = []
    for _ in range(args.runs):
        queue = context.Queue()
        process = context.Process(target=_run, args=(scenario, data, args.seed,
                                                     params or None, queue))
        process.start()
        rows.append(queue.get())
        process.join()
        print(json.dumps(rows[-1]), flush=True)

    def median(key):
        return round(statistics.median(row[key] for row in rows), 3)

    print(json.dumps({
        "summary": True, "preset": args.preset, "tasks": len(scenario.tasks),
        "seed": args.seed, "params": params, "runs": len(rows),
        "solve_s": median("solve_s"), "write_s": median("write_s"),
        "solve_write_s": round(statistics.median(r["solve_s"] + r["write_s"] for r in rows), 3),
        "solve_cpu_s": median("solve_cpu_s"), "write_cpu_s": median("write_cpu_s"),
        "solve_write_cpu_s": round(statistics.median(r["solve_cpu_s"] + r["write_cpu_s"]
                                                     for r in rows), 3),
        "load_avg": median("load_avg"), "plan_sha": sorted({r["plan_sha"] for r in rows})}),
        flush=True)


if __name__ == "__main__":
    main()
