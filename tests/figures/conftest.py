"""A small results directory made by real solves (the runner's ``runs.jsonl`` format)."""

from __future__ import annotations

import csv
import dataclasses
import json
import time

import pytest

from mctp.experiments.records import plan_file_name, write_plan
from mctp.scenario.definition import save_scenario

#: (label, q1, seeds) of the two cases, like the paper's Case 1 and Case 2.
CASES = (("case1", 0.05, (2, 3)), ("case2", 0.5, (3,)))
#: The paper's GA without the memetic step, so that some plans conflict before holding.
PARAMS = {"population": 16, "generations": 4, "memetic": 0, "offspring_ls": 0.0}
#: Upper-level limit of each solve (s), so that the fixture stays quick on a busy machine.
TIME_LIMIT_S = 6.0


def _record(run_id: str, label: str, seed: int, schedule, runtime_s: float) -> dict:
    from mctp.plans.schedule import solver_records

    o, c, s = schedule.objective, schedule.conflicts, schedule.stats
    up, low = solver_records(s)
    low = low or {}
    return {"run_id": run_id, "experiment": "figures-fixture", "scenario": label,
            "scenario_key": f"paper-virtual-{label}",
            "scenario_file": f"scenarios/{label}/scenario.toml",
            "solver": f"{schedule.upper}/{schedule.lower}", "upper": schedule.upper,
            "lower": schedule.lower, "params": PARAMS, "seed": seed,
            "time_limit_s": TIME_LIMIT_S, "status": "ok", "error": None,
            "upper_status": up["status"], "lower_status": low.get("status"),
            "feasible": s.get("feasible"), "F": o["F"], "f1_uavs": o["f1_uavs"],
            "f2_distance_m": o["f2_distance_m"],
            "f3_makespan_s": o["f3_makespan_s"], "f4_hold_s": o["f4_hold_s"],
            "conflicts_before": c["before"], "conflicts_after": c["after"],
            "lower_gap": low.get("gap"), "plan_file": plan_file_name(run_id),
            "history": up["history"],
            "stats": {"runtime_s": runtime_s, "upper_runtime_s": up["runtime_s"],
                      "lower_runtime_s": low.get("runtime_s"),
                      "geometry_s": s["geometry_s"]}}


@pytest.fixture(scope="session")
def results_dir(tmp_path_factory, virtual_scenario, virtual_flight_data):
    """``DIR`` with runs.jsonl, results.csv, plans/ and scenarios/: 3 small GA runs, 1 error."""
    from mctp.pipeline.bilevel import solve

    out = tmp_path_factory.mktemp("results")
    records = []
    for label, q1, seeds in CASES:
        scenario = dataclasses.replace(
            virtual_scenario, objective=dataclasses.replace(virtual_scenario.objective, q1=q1))
        save_scenario(scenario, out / "scenarios" / label / "scenario.toml")
        for seed in seeds:
            run_id = f"{label}-deap-highs-{seed}"
            t0 = time.perf_counter()
            schedule = solve(scenario, upper="deap", lower="highs", seed=seed, params=PARAMS,
                             time_limit_s=TIME_LIMIT_S, flight_data=virtual_flight_data)
            write_plan(out, run_id, schedule)  # compact, as the runner writes it
            records.append(_record(run_id, label, seed, schedule, time.perf_counter() - t0))
    failed = dict(records[0], run_id="case1-milp-highs-3", solver="milp/highs", upper="milp",
                  status="error", error="milp: time limit with no plan", F=None,
                  plan_file=None, history=[])
    records.append(failed)
    with (out / "runs.jsonl").open("w", encoding="utf-8") as fh:
        for record in records:
            fh.write(json.dumps(record) + "\n")
    columns = [k for k in records[0] if k not in ("params", "history", "stats")]
    with (out / "results.csv").open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, columns, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(records)
    return out


@pytest.fixture(scope="session")
def pruned_results_dir(results_dir, tmp_path_factory):
    """A copy of ``results_dir`` pruned by ``experiments/compact_plans.py --keep best``:
    the plan of the best run of each case only."""
    import importlib.util
    import shutil
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "experiments" / "compact_plans.py"
    spec = importlib.util.spec_from_file_location("compact_plans", script)
    compact_plans = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(compact_plans)
    out = tmp_path_factory.mktemp("pruned") / "results"
    shutil.copytree(results_dir, out)
    assert compact_plans.main([str(out), "--keep", "best"]) == 0
    return out


@pytest.fixture(scope="session")
def records(results_dir):
    """The fixture's records as read by :func:`mctp.figures.records.read_runs`."""
    from mctp.figures.records import read_runs

    return read_runs(results_dir)


@pytest.fixture(scope="session")
def conflicted_run(results_dir, records):
    """(scenario, schedule) of the ok run with the most conflicts before holding."""
    from mctp.figures.records import load_run_plan, run_scenario

    record = max((r for r in records if r["status"] == "ok"),
                 key=lambda r: r["conflicts_before"])
    if record["conflicts_before"] == 0:
        pytest.skip("no fixture run has a conflict before holding (the GA changed?)")
    return run_scenario(results_dir, record), load_run_plan(results_dir, record)
