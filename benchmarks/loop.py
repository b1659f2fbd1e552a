"""The bilevel loop on busy-virtual: the whole ``mctp solve --upper deap --lower highs``.

Runs, in this process, what ``mctp solve SCENARIO --upper deap --lower highs`` runs on the
busy-virtual preset (the GA with HiGHS in its fitness, then the final deconfliction;
geometry from the cache, built on the first run), and prints one JSON line per seed: wall
seconds of the whole solve and of its parts (geometry, upper level, the loop's lower
solves, final lower level), the loop's counts (plans asked, screened by priority planning,
settled by the screen, solved by HiGHS), F, holding, conflicts before and after, the GA's
generations, a fingerprint of the plan (its drones' visits and holds: equal fingerprints,
equal plans), the loop's lower calls that reached their wall-clock backstop
(``loop.wall_stops``; 0: the loop's answers did not depend on the load) and the load
average when it ended::

    .venv/bin/python benchmarks/loop.py [--seeds 1] [--time-limit S] [--param K=V ...]
        [--loop-lower NAME] [--hog N]

``--hog N`` runs N busy processes beside the solve (a loaded machine): the loop's lower
solves stop on a deterministic work limit (``mctp.pipeline.oracle.LOOP_WORK_LIMIT``), so the plan
of a solve without a time limit is the same with or without them.

Target (2 cores, issue 12): the default solve (no time limit, GA 100 x 200) <= 60 s wall.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing
import os
import time

from mctp.cli.parser import parse_params


def run(seed: int, time_limit_s: float | None, params: dict, loop_lower: str | None) -> dict:
    """One whole solve of busy-virtual; its figures."""
    from mctp.pipeline.bilevel import solve
    from mctp.scenario.presets import busy_virtual

    scenario = busy_virtual(seed=7)
    start = time.perf_counter()
    schedule = solve(scenario, upper="deap", lower="highs", seed=seed,
                     time_limit_s=time_limit_s, params=params or None, cache=True,
                     loop_lower=loop_lower)
    wall = time.perf_counter() - start
    stats = schedule.stats
    visits = [[u.id, [v.to_json() for v in u.visits]] for u in schedule.uavs]
    fingerprint = hashlib.sha256(json.dumps(visits, sort_keys=True).encode()).hexdigest()
    upper, lower = stats["upper"], stats.get("lower", {})
    return {"seed": seed, "time_limit_s": time_limit_s, "params": params,
            "wall_s": round(wall, 2), "geometry_s": stats["geometry_s"],
            "geometry_cache": stats.get("geometry_cache"),
            "upper_s": upper["runtime_s"], "generations": upper["iterations"],
            "termination": upper["termination"], "loop": stats.get("loop"),
            "lower_s": lower.get("runtime_s"), "F": round(schedule.objective["F"], 4),
            "f1_uavs": schedule.objective["f1_uavs"],
            "f4_hold_s": round(schedule.objective["f4_hold_s"], 1),
            "conflicts": schedule.conflicts, "plan": fingerprint[:12],
            "load_average": [round(x, 2) for x in os.getloadavg()]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[1])
    parser.add_argument("--time-limit", type=float, default=None)
    parser.add_argument("--param", action="append", default=[], metavar="K=V")
    parser.add_argument("--loop-lower", default=None)
    parser.add_argument("--hog", type=int, default=0, metavar="N",
                        help="busy processes to run beside the solve (load)")
    args = parser.parse_args()
    params = parse_params(args.param)  # JSON values, else strings (as `mctp solve`)
    hogs = [multiprocessing.get_context("spawn").Process(target=_spin, daemon=True)
            for _ in range(args.hog)]
    for hog in hogs:
        hog.start()
    try:
        for seed in args.seeds:
            print(json.dumps({**run(seed, args.time_limit, params, args.loop_lower),
                              "hogs": args.hog}), flush=True)
    finally:
        for hog in hogs:
            hog.terminate()


def _spin() -> None:
    """A busy process (``--hog``)."""
    while True:
        pass


if __name__ == "__main__":
    main()
