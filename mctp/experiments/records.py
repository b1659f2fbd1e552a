"""Run records: one JSON line per finished run in ``runs.jsonl``, plans, ``results.csv``.

Plans are compact (``plans/<run_id>.plan.json.gz``, see
:func:`mctp.plans.plan_file.save_compact_plan`): the same document as ``mctp solve -o``
writes, gzip of JSON without indentation, byte-for-byte reproducible.

Every write is crash-safe: a record line is built whole and appended with one write,
flush and fsync (a truncated last line, from a kill mid-write, is ignored on reading and
cut off before the next append); plans and the CSV are written to a temporary file and
moved into place with :func:`os.replace`.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any

from mctp.errors import InputError
from mctp.plans.plan_file import COMPACT_PLAN_SUFFIX

RUNS_FILE = "runs.jsonl"
RESULTS_FILE = "results.csv"
PLANS_DIR = "plans"
#: How a run's plan file is named: ``plans/<run_id>`` and this.
PLAN_SUFFIX = COMPACT_PLAN_SUFFIX
#: Set (``true``, with ``"plan_file": null``) on the record of a finished run whose plan was
#: deleted to keep a committed results folder small (``experiments/compact_plans.py --keep
#: best``); the record still holds its F, f1..f4, conflicts and statuses, and the runner
#: counts the run as done.
PLAN_PRUNED = "plan_pruned"

#: Record fields in order; ``stats`` holds the wall-clock values.
RECORD_FIELDS = (
    "run_id", "experiment", "scenario", "scenario_key", "scenario_file", "solver", "upper",
    "lower", "params", "seed", "time_limit_s", "status", "error", "upper_status",
    "lower_status", "feasible", "F", "f1_uavs", "f2_distance_m", "f3_makespan_s",
    "f4_hold_s", "conflicts_before", "conflicts_after", "lower_gap", "plan_file", "history",
    "stats")

#: Wall-clock fields under a record's ``stats``.
STATS_FIELDS = ("runtime_s", "upper_runtime_s", "lower_runtime_s", "geometry_s", "host",
                "finished_at")

_OBJECTIVE_FIELDS = ("F", "f1_uavs", "f2_distance_m", "f3_makespan_s", "f4_hold_s")


def json_safe(value: Any) -> Any:
    """``value`` with numpy scalars made plain and non-finite floats made ``None``."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, str | bytes):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def one_line(message: object) -> str:
    """The first non-empty line of ``message`` (error messages go in one line)."""
    lines = [line.strip() for line in str(message).splitlines() if line.strip()]
    return lines[0] if lines else ""


def base_record(spec, scenario_name: str) -> dict:
    """The fields of a record that the run's spec decides, the rest empty."""
    record: dict[str, Any] = dict.fromkeys(RECORD_FIELDS)
    record.update(run_id=spec.run_id, experiment=spec.experiment,
                  scenario=spec.scenario.label or scenario_name, scenario_key=spec.scenario.key,
                  solver=spec.solver.name, upper=spec.solver.upper, lower=spec.solver.lower,
                  params=spec.solver.params_dict, seed=spec.seed,
                  time_limit_s=spec.time_limit_s, history=[], stats={})
    return record


def fill_from_schedule(record: dict, schedule) -> dict:
    """Copy a :class:`mctp.plans.schedule.Schedule`'s results into ``record``: the flat
    fields (``upper_status``, ``lower_status``, ``lower_gap``, ``history``, the runtimes)
    come from the nested result records of its ``stats``."""
    from mctp.plans.schedule import solver_records

    stats = schedule.stats or {}
    upper, lower = solver_records(stats)
    lower = lower or {}
    objective = schedule.objective or {}
    conflicts = schedule.conflicts or {}
    record.update(
        status="ok", error=None,
        upper_status=upper.get("status"),
        lower_status=lower.get("status"),
        feasible=stats.get("feasible"),
        conflicts_before=conflicts.get("before"), conflicts_after=conflicts.get("after"),
        lower_gap=lower.get("gap"),
        plan_file=plan_file_name(record["run_id"]),
        history=[list(h) for h in upper.get("history") or []])
    for name in _OBJECTIVE_FIELDS:
        record[name] = objective.get(name)
    record["stats"].update(upper_runtime_s=upper.get("runtime_s"),
                           lower_runtime_s=lower.get("runtime_s"))
    return record


# --------------------------------------------------------------------- runs.jsonl


def read_records(folder: str | Path) -> list[dict]:
    """Every record in ``folder/runs.jsonl`` in file order (``[]`` when there is none).

    A last line without its newline (cut by a kill mid-write) or that is not JSON is
    ignored; a bad line elsewhere raises :class:`InputError` naming it.
    """
    path = Path(folder) / RUNS_FILE
    if not path.exists():
        return []
    text = path.read_text(encoding="utf-8")
    lines = text.split("\n")
    records = []
    for number, line in enumerate(lines, 1):
        if not line.strip():
            continue
        is_last = number == len(lines)  # no newline after it
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            if is_last:
                continue
            raise InputError(f"{path}: line {number} is not a JSON record") from None
        if is_last:
            continue  # complete JSON but never finished with its newline: not committed
        if not isinstance(record, dict) or "run_id" not in record:
            raise InputError(f"{path}: line {number} is not a run record")
        records.append(record)
    return records


def cut_partial_line(folder: str | Path) -> None:
    """Cut an unfinished last line off ``runs.jsonl`` so that appends start clean."""
    path = Path(folder) / RUNS_FILE
    if not path.exists():
        return
    with path.open("rb+") as fh:
        data = fh.read()
        if not data or data.endswith(b"\n"):
            return
        fh.truncate(data.rfind(b"\n") + 1)
        fh.flush()
        os.fsync(fh.fileno())


def record_line(record: dict) -> str:
    """``record`` as its ``runs.jsonl`` line (without the newline)."""
    return json.dumps(json_safe(record), allow_nan=False, separators=(",", ":"))


def append_record(folder: str | Path, record: dict) -> None:
    """Append ``record`` as one line with a single write, flush and fsync."""
    line = record_line(record) + "\n"
    fd = os.open(Path(folder) / RUNS_FILE, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
    try:
        data = line.encode("utf-8")
        written = os.write(fd, data)
        while written < len(data):  # pragma: no cover - regular files write whole
            written += os.write(fd, data[written:])
        os.fsync(fd)
    finally:
        os.close(fd)


# --------------------------------------------------------------- plans and tables


def replace_atomically(path: Path, write) -> None:
    """Call ``write(tmp_path)`` on a temporary file beside ``path``, then move it there."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        with open(tmp, "rb") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def plan_file_name(run_id: str) -> str:
    """Where a run's plan is written, relative to the experiment folder."""
    return f"{PLANS_DIR}/{run_id}{PLAN_SUFFIX}"


def write_plan(folder: str | Path, run_id: str, schedule) -> str:
    """Write the schedule's compact ``mctp.plan/1`` file; return its path relative to
    ``folder``."""
    from mctp.plans.plan_file import save_compact_plan

    relative = plan_file_name(run_id)
    replace_atomically(Path(folder) / relative,
                        lambda tmp: save_compact_plan(schedule, tmp))
    return relative


def flat_row(record: dict) -> dict:
    """A record as one flat CSV row: ``params`` as JSON, ``stats_*`` columns, no history."""
    row = {k: v for k, v in record.items() if k not in ("history", "stats", "params")}
    row["params"] = json.dumps(record.get("params") or {}, sort_keys=True)
    for key in STATS_FIELDS:
        row[f"stats_{key}"] = (record.get("stats") or {}).get(key)
    return row


def write_results_csv(folder: str | Path, records: list[dict]) -> Path:
    """Rewrite ``folder/results.csv`` from ``records`` (pandas if installed, else csv).

    A ``plan_pruned`` column follows ``plan_file`` when some record has its plan pruned.
    """
    path = Path(folder) / RESULTS_FILE
    rows = [flat_row(r) for r in records]
    columns = [k for k in RECORD_FIELDS if k not in ("history", "stats")]
    if any(r.get(PLAN_PRUNED) for r in records):
        columns.insert(columns.index("plan_file") + 1, PLAN_PRUNED)
    columns += [f"stats_{k}" for k in STATS_FIELDS]

    def write(tmp: Path) -> None:
        try:
            import pandas as pd
        except ImportError:
            import csv

            with tmp.open("w", newline="", encoding="utf-8") as fh:
                writer = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
                writer.writeheader()
                writer.writerows(rows)
        else:
            pd.DataFrame(rows, columns=columns).to_csv(tmp, index=False)

    replace_atomically(path, write)
    return path
