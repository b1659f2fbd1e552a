"""Upper-level quality: deap against OR-Tools and the MILP on a fixed instance set.

Prints one JSON document::

    .venv/bin/python benchmarks/upper_quality.py [--instances A,B,...] [--seeds 1,2,3,4,5]
        [--ortools-seeds S,...] [--x10-seeds S,...] [--skip-ortools] [--skip-milp]
        [--skip-10x] [--update-best-known]

Instances: :mod:`upper_instances` (paper-virtual q1 = 0.05 and 0.5, real-scale 20 and 200
tasks, ten random 8-task instances; the scenario ones are cached under /tmp). Per
instance: the best-known F (the best any backend ever found, kept in
``benchmarks/upper_best_known.json``; ``--update-best-known`` writes improvements back),
and per backend setting over the seeds the mean, worst and best F, the mean gap to the
best known and the mean wall and CPU time (the
machine is shared: wall time depends on the load; the load average is reported):

- ``deap``: the default settings, and ``deap-10x`` with ten times the generations (the
  same trajectory run longer, so never worse per seed);
- ``deap-60s``: on instances of more than 100 tasks, the default settings cut at 60 s
  (to compare with OR-Tools at the same time); there the whole default budget and the
  10x one run only with ``--full-large``;
- ``ortools-20s`` and ``ortools-60s`` (over ``--ortools-seeds``, default the seeds);
- ``milp`` (one run, 60 s; its F counts only when proven optimal) on instances of at
  most 10 tasks.

For the random instances the report also counts how many reach the MILP optimum with
deap's default settings and the seed equal to the instance number.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from upper_instances import INSTANCES, instance  # noqa: E402

from mctp.solvers.registry import UPPER_BACKENDS  # noqa: E402
from mctp.solvers.upper.deap_ga import resolved_config  # noqa: E402

BEST_KNOWN = Path(__file__).resolve().parent / "upper_best_known.json"


def _run(backend: str, problem, seed: int, time_limit=None, params=None) -> dict:
    solve = UPPER_BACKENDS[backend].load()
    t0, c0 = time.perf_counter(), time.process_time()
    res = solve(problem, seed=seed, time_limit_s=time_limit, params=params)
    ev = res.evaluation
    return {"seed": seed, "F": res.objective if ev is not None and ev.feasible else None,
            "status": res.status, "s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - c0,
            "uavs": ev.f1_uavs if ev is not None else None}


def _summary(runs: list[dict], best_known: float | None) -> dict:
    fs = [r["F"] for r in runs if r["F"] is not None]
    out = {"runs": len(runs), "feasible": len(fs),
           "F": [round(f, 5) if f is not None else None for f in (r["F"] for r in runs)],
           "s_mean": round(sum(r["s"] for r in runs) / len(runs), 2),
           "s_max": round(max(r["s"] for r in runs), 2),
           "cpu_s_mean": round(sum(r["cpu_s"] for r in runs) / len(runs), 2)}
    if fs:
        mean = sum(fs) / len(fs)
        out.update(mean=round(mean, 5), worst=round(max(fs), 5), best=round(min(fs), 5))
        if best_known:
            out["mean_gap_pct"] = round(100 * (mean / best_known - 1), 3)
            out["worst_gap_pct"] = round(100 * (max(fs) / best_known - 1), 3)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", default=",".join(INSTANCES),
                        help="comma-separated names (default: all)")
    parser.add_argument("--seeds", default="1,2,3,4,5")
    parser.add_argument("--ortools-seeds", default=None, help="default: --seeds")
    parser.add_argument("--x10-seeds", default=None, help="seeds of deap-10x (default: --seeds)")
    parser.add_argument("--skip-ortools", action="store_true")
    parser.add_argument("--skip-milp", action="store_true")
    parser.add_argument("--skip-10x", action="store_true")
    parser.add_argument("--update-best-known", action="store_true")
    parser.add_argument("--full-large", action="store_true",
                        help="on instances of more than 100 tasks also run deap's whole "
                             "default budget (slow); else only deap-60s")
    args = parser.parse_args()
    names = [s for s in args.instances.split(",") if s]
    unknown = sorted(set(names) - set(INSTANCES))
    if unknown:
        parser.error(f"unknown instance(s) {unknown}; choose from {list(INSTANCES)}")
    seeds = [int(s) for s in args.seeds.split(",")]
    ort_seeds = [int(s) for s in (args.ortools_seeds or args.seeds).split(",")]
    x10_seeds = [int(s) for s in (args.x10_seeds or args.seeds).split(",")]
    best_known = json.loads(BEST_KNOWN.read_text()) if BEST_KNOWN.exists() else {}
    # compile the numba code before anything is timed
    UPPER_BACKENDS["deap"].load()(instance("rand8-1"), params={"generations": 2})
    out = {"machine": {"cores": os.cpu_count(), "load_avg": os.getloadavg()},
           "ran": {"instances": names, "seeds": seeds, "ortools_seeds": ort_seeds,
                   "x10_seeds": x10_seeds, "ortools": not args.skip_ortools,
                   "milp": not args.skip_milp, "deap_10x": not args.skip_10x},
           "instances": []}
    reached = []
    for name in names:
        problem = instance(name)
        bk = best_known.get(name, {}).get("F")
        row: dict = {"instance": name, "tasks": problem.n_tasks,
                     "stations": problem.n_stations, "q1": problem.weights.q1}
        results: dict[str, list[dict]] = {}
        large = problem.n_tasks > 100
        if not large or args.full_large:
            results["deap"] = [_run("deap", problem, s) for s in seeds]
        if not args.skip_10x and not large:
            results["deap-10x"] = [_run("deap", problem, s,
                                        params={"generations": 10 * resolved_config(
                                            None, problem.n_tasks).generations})
                                   for s in x10_seeds]
        if large:
            results["deap-60s"] = [_run("deap", problem, s, time_limit=60) for s in seeds]
        if not args.skip_ortools:
            for limit in (20, 60):
                results[f"ortools-{limit}s"] = [_run("ortools", problem, s, time_limit=limit)
                                                for s in ort_seeds]
        if not args.skip_milp and problem.n_tasks <= 10:
            exact = _run("milp", problem, 0, time_limit=60, params={"mip_gap": 1e-6})
            results["milp"] = [exact]
            if exact["status"] == "optimal":
                row["optimum"] = exact["F"]
            elif best_known.get(name, {}).get("by", "").startswith("milp (proven"):
                row["optimum"] = bk  # proven by an earlier run (this one hit its limit)
        if name.startswith("rand8-") and "optimum" in row:
            own = _run("deap", problem, int(name.split("-")[1]))
            row["deap_seed_eq_instance"] = own["F"]
            reached.append(own["F"] <= row["optimum"] * (1 + 1e-6))
        found = [r["F"] for rs in results.values() for r in rs if r["F"] is not None]
        if found and (bk is None or min(found) < bk - 1e-9):
            winner = min(((r["F"], k) for k, rs in results.items() for r in rs
                          if r["F"] is not None))
            if args.update_best_known:
                best_known[name] = {"F": winner[0], "by": winner[1]}
            row["new_best"] = {"F": winner[0], "by": winner[1], "was": bk}
            bk = winner[0] if bk is None else min(bk, winner[0])
        row["best_known"] = bk
        row["backends"] = {k: _summary(rs, bk) for k, rs in results.items()}
        if "deap-10x" in results and "deap" in results:
            # on the seeds both ran
            base = {r["seed"]: r["F"] for r in results["deap"]}
            pairs = [(base[r["seed"]], r["F"]) for r in results["deap-10x"]
                     if r["seed"] in base and r["F"] is not None and base[r["seed"]] is not None]
            row["deap_10x_no_worse"] = bool(pairs) and \
                sum(x for _, x in pairs) <= sum(d for d, _ in pairs) + 1e-9
        out["instances"].append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)
    if reached:
        out["random8_deap_reaches_optimum"] = f"{sum(reached)}/{len(reached)}"
    if args.update_best_known:
        BEST_KNOWN.write_text(json.dumps(best_known, indent=1, sort_keys=True) + "\n")
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
