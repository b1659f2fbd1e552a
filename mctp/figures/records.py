"""Reading an experiment's results directory: run records, their plans and scenarios.

A results directory ``DIR`` holds ``runs.jsonl`` (one JSON object per run: ``run_id``,
``experiment``, ``scenario``, ``scenario_key``, ``upper``, ``lower``, ``params``,
``seed``, ``time_limit_s``, ``status`` ("ok" / "error"), ``error``, ``upper_status``,
``lower_status``, ``F``, ``f1_uavs``, ``f2_distance_m``, ``f3_makespan_s``,
``f4_hold_s``, ``conflicts_before``, ``conflicts_after``, ``lower_gap``, ``plan_file``,
``history`` and ``stats`` with ``runtime_s`` ...), ``results.csv``, the plans under
``DIR/plans/`` (``<run_id>.plan.json.gz``; indented ``.json`` plans read as well) and
the scenarios under ``DIR/scenarios/``. A record with ``"plan_pruned": true`` has no plan
(``plan_file`` null): a committed folder keeps only the plan of each case's best run
(:func:`best_runs`), which is what the tables, figures and notebook read. Records are
read by the runner's reader; :mod:`mctp.experiments.report` aggregates them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from mctp.errors import InputError
from mctp.experiments.records import PLAN_PRUNED

RUNS_FILE = "runs.jsonl"


def read_runs(results_dir: str | Path) -> list[dict]:
    """The run records of ``results_dir/runs.jsonl``, one per ``run_id`` (the last one).

    The runner's own reader, :func:`mctp.experiments.report.load_records`: a last line
    without its newline (a run killed while writing) is left out.

    Raises
    ------
    InputError
        The file is missing, or a line is not a run record.
    """
    from mctp.experiments.report import load_records

    return load_records(results_dir)


def case_key(record: dict) -> str:
    """The record's case: ``scenario_key``, else ``scenario``."""
    return str(record.get("scenario_key") or record.get("scenario") or "?")


def case_label(record: dict) -> str:
    """How a case is shown: the scenario's label, else its key."""
    return str(record.get("scenario") or record.get("scenario_key") or "?")


def solver_label(record: dict) -> str:
    """How a solver pair is shown: the record's ``solver``, else ``upper/lower``."""
    return str(record.get("solver") or f"{record.get('upper')}/{record.get('lower')}")


def is_ok(record: dict) -> bool:
    """Whether the run finished with a plan and a finite F."""
    f = record.get("F")
    return record.get("status") == "ok" and isinstance(f, int | float) and math.isfinite(f)


def best_runs(records: list[dict]) -> dict[str, dict]:
    """The ok run with the lowest F of each case (ties: the first), by case key, sorted."""
    best: dict[str, dict] = {}
    for record in records:
        if is_ok(record):
            key = case_key(record)
            if key not in best or record["F"] < best[key]["F"]:
                best[key] = record
    return dict(sorted(best.items()))


def pair_labels(records: list[dict]) -> dict[tuple, str]:
    """A label per solver setting (solver, params, time limit) of the records.

    The label is the solver's name, with the parameters and limit added only where two
    settings of one name would otherwise read the same.
    """
    settings = sorted({pair_key(r) for r in records})
    names = [s[0] for s in settings]
    labels = {}
    for setting in settings:
        name, params, limit = setting
        if names.count(name) == 1:
            labels[setting] = name
        else:
            extra = " ".join(f"{k}={v}" for k, v in json.loads(params).items())
            labels[setting] = f"{name} {extra}" + ("" if limit is None else f" {limit:g} s")
    return labels


def pair_key(record: dict) -> tuple:
    """What tells solver settings apart: (solver label, parameters as JSON, time limit)."""
    return (solver_label(record), json.dumps(record.get("params") or {}, sort_keys=True),
            record.get("time_limit_s"))


def plan_path(results_dir: str | Path, record: dict) -> Path:
    """Where a record's plan is: ``plan_file`` under ``DIR`` or ``DIR/plans``."""
    name = record.get("plan_file")
    if not name and record.get(PLAN_PRUNED):
        raise InputError(f"run '{record.get('run_id')}': its plan was pruned (a committed "
                         "results folder keeps the plan of the best run of each case only)")
    if not name:
        raise InputError(f"run '{record.get('run_id')}': has no plan_file "
                         f"(status {record.get('status')})")
    base = Path(results_dir)
    for candidate in (base / name, base / "plans" / name):
        if candidate.is_file():
            return candidate
    raise InputError(f"run '{record.get('run_id')}': plan file {base / name} not found")


def load_run_plan(results_dir: str | Path, record: dict):
    """The :class:`mctp.plans.schedule.Schedule` of a record."""
    from mctp.plans.plan_file import read_plan_file as load_schedule

    return load_schedule(plan_path(results_dir, record))


def run_scenario(results_dir: str | Path, record: dict):
    """The :class:`mctp.scenario.definition.Scenario` a record was solved on.

    Looked up, in order: the record's ``scenario_file`` (relative to ``DIR`` unless
    absolute), ``DIR/scenarios/<scenario_key>.toml``, then ``scenario`` as a path.
    """
    from mctp.scenario.definition import load_scenario

    base = Path(results_dir)
    tried = []
    candidates = []
    if record.get("scenario_file"):
        candidates.append(base / str(record["scenario_file"]))
    if record.get("scenario_key"):
        candidates.append(base / "scenarios" / f"{record['scenario_key']}.toml")
    if record.get("scenario"):
        candidates.append(Path(str(record["scenario"])))
    for candidate in candidates:
        if candidate.suffix == ".toml" and candidate.is_file():
            return load_scenario(candidate)
        tried.append(str(candidate))
    raise InputError(f"run '{record.get('run_id')}': its scenario was not found (tried: "
                     f"{', '.join(tried) or 'nothing: no scenario_file or scenario_key'})")
