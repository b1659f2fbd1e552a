"""The GA's upper level at city scale: time and F at 200, 500 and 1,000 tasks (issue 11).

Prints one JSON document::

    .venv/bin/python benchmarks/upper_scale.py [--instances rs200,euclid200,euclid500,euclid1000]
        [--seeds 1,2,3] [--param KEY=VALUE ...] [--time-limit S] [--breakdown]

Instances (:mod:`upper_instances`): ``rs200`` (real-scale, 200 tasks / 20 stations, built
legs) and ``euclid200/500/1000`` (the real-scale preset's terminals, stations = tasks / 10,
straight-line flight data fitted on ``rs200``: the upper level alone at sizes whose legs
take long to build). Per instance and seed: wall and CPU seconds of ``deap`` with its
default settings (plus ``--param``), the generations run, F, f1 and why it stopped; per
instance the means, and across sizes the growth of the mean wall time from the smallest
to the largest euclid instance with its fitted exponent. ``--breakdown`` adds where the
time goes (decoding the population, the memetic searches of the best, the offspring
descents, the rest being DEAP's variation and selection and Python), measured by wrapping
the GA's calls. The machine is shared: the load average is reported with the figures.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from upper_instances import instance  # noqa: E402

from mctp.solvers.registry import UPPER_BACKENDS  # noqa: E402
from mctp.solvers.upper import deap_ga, decoder, local_search  # noqa: E402


class _Breakdown:
    """Seconds spent in the GA's decoder and local-search calls (wrapped)."""

    def __init__(self) -> None:
        self.s = {"decode_s": 0.0, "memetic_s": 0.0, "offspring_ls_s": 0.0}
        self._decode = decoder.decode_population
        self._improve = local_search.improve_chromosome

    def __enter__(self) -> _Breakdown:
        def decode(*args):
            t0 = time.perf_counter()
            out = self._decode(*args)
            self.s["decode_s"] += time.perf_counter() - t0
            return out

        def improve(*args):
            t0 = time.perf_counter()
            out = self._improve(*args)
            iterations = args[3]  # (order, alloc, problem, iterations, ...)
            self.s["memetic_s" if iterations else "offspring_ls_s"] += \
                time.perf_counter() - t0
            return out

        decoder.decode_population = decode
        local_search.improve_chromosome = improve
        return self

    def __exit__(self, *exc) -> None:
        decoder.decode_population = self._decode
        local_search.improve_chromosome = self._improve


def _run(problem, seed: int, params: dict, time_limit, breakdown: bool) -> dict:
    solve = UPPER_BACKENDS["deap"].load()
    t0, c0 = time.perf_counter(), time.process_time()
    if breakdown:
        with _Breakdown() as b:
            res = solve(problem, seed=seed, time_limit_s=time_limit, params=params)
        parts = {k: round(v, 2) for k, v in b.s.items()}
    else:
        res = solve(problem, seed=seed, time_limit_s=time_limit, params=params)
        parts = {}
    wall = time.perf_counter() - t0
    ev = res.evaluation
    out = {"seed": seed, "wall_s": round(wall, 2), "cpu_s": round(time.process_time() - c0, 2),
           "generations": res.iterations, "termination": res.termination,
           "feasible": bool(ev is not None and ev.feasible), "F": round(res.objective, 5),
           "f1": ev.f1_uavs if ev is not None else None, **parts}
    if parts:
        out["other_s"] = round(wall - sum(parts.values()), 2)
    return out


def _value(text: str):
    for cast in (int, float):
        try:
            return cast(text)
        except ValueError:
            pass
    return {"none": None, "true": True, "false": False}.get(text.lower(), text)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--instances", default="rs200,euclid200,euclid500,euclid1000")
    parser.add_argument("--seeds", default="1,2,3")
    parser.add_argument("--param", action="append", default=[], metavar="KEY=VALUE")
    parser.add_argument("--time-limit", type=float, default=None)
    parser.add_argument("--breakdown", action="store_true")
    args = parser.parse_args()
    params = {}
    for item in args.param:
        key, sep, value = item.partition("=")
        if not sep:
            parser.error(f"--param {item!r}: expected KEY=VALUE")
        params[key] = _value(value)
    seeds = [int(s) for s in args.seeds.split(",")]
    # compile the numba code before anything is timed
    deap_ga.solve(instance("rand8-1"), deap_ga.DeapConfig(generations=2))
    out = {"machine": {"cores": os.cpu_count(), "load_avg_start": os.getloadavg()},
           "params": params, "time_limit_s": args.time_limit, "instances": []}
    for name in [s for s in args.instances.split(",") if s]:
        problem = instance(name)
        runs = [_run(problem, s, params, args.time_limit, args.breakdown) for s in seeds]
        row = {"instance": name, "tasks": problem.n_tasks, "stations": problem.n_stations,
               "runs": runs,
               "wall_s_mean": round(sum(r["wall_s"] for r in runs) / len(runs), 2),
               "F_mean": round(sum(r["F"] for r in runs) / len(runs), 5),
               "load_avg": os.getloadavg()}
        out["instances"].append(row)
        print(json.dumps(row), file=sys.stderr, flush=True)
    euclid = [r for r in out["instances"] if r["instance"].startswith("euclid")]
    if len(euclid) >= 2:
        lo, hi = euclid[0], euclid[-1]
        ratio = hi["wall_s_mean"] / max(lo["wall_s_mean"], 1e-9)
        out["growth"] = {"from": lo["instance"], "to": hi["instance"],
                         "wall_ratio": round(ratio, 2),
                         "exponent": round(math.log(ratio) / math.log(hi["tasks"] / lo["tasks"]),
                                           2)}
    out["machine"]["load_avg_end"] = os.getloadavg()
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
