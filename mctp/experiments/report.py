"""Experiment reports: records grouped per scenario x solver pair, aggregated over seeds.

:func:`load_records` reads an output folder and :func:`summary_table` aggregates; both are
meant for notebooks and scripts as much as for ``mctp experiment report``.
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path

from mctp.errors import InputError
from mctp.experiments.records import RUNS_FILE, read_records

#: The columns of :func:`summary_table`, in order.
SUMMARY_COLUMNS = (
    "scenario", "scenario_key", "solver", "upper", "lower", "params", "time_limit_s",
    "runs", "ok", "F_mean", "F_best", "F_worst", "f1_uavs_mean", "f2_distance_m_mean",
    "f3_makespan_s_mean", "f4_hold_s_mean", "conflicts_before_mean", "conflicts_after_mean",
    "runtime_s_mean")

_MEANS = ("f1_uavs", "f2_distance_m", "f3_makespan_s", "f4_hold_s", "conflicts_before",
          "conflicts_after")


def load_records(folder: str | Path) -> list[dict]:
    """The records of an experiment folder, one per ``run_id`` (the last if repeated).

    Raises
    ------
    InputError
        When ``folder`` holds no ``runs.jsonl``.
    """
    folder = Path(folder)
    if not (folder / RUNS_FILE).is_file():
        raise InputError(f"{folder}: no {RUNS_FILE} here: no such file (run 'mctp experiment "
                         "run' first)")
    latest: dict[str, dict] = {}
    for record in read_records(folder):
        latest.pop(record["run_id"], None)
        latest[record["run_id"]] = record
    return list(latest.values())


def _mean(values: list) -> float | None:
    values = [v for v in values if v is not None]
    return statistics.fmean(values) if values else None


def group_key(record: dict) -> tuple:
    """What makes a row of the report: the scenario and the solver pair with its settings."""
    return (record.get("scenario_key"), record.get("upper"), record.get("lower"),
            json.dumps(record.get("params") or {}, sort_keys=True), record.get("time_limit_s"))


def summary_table(records: list[dict]) -> list[dict]:
    """One row per scenario x solver pair (with its parameters and time limit).

    Parameters
    ----------
    records
        Run records (:func:`load_records`).

    Returns
    -------
    list of dict
        Rows with the keys of :data:`SUMMARY_COLUMNS`, sorted by scenario then solver.
        ``runs`` counts every record and ``ok`` those with status ``"ok"``; every other
        figure is over the ok runs only (``None`` when there is none): the mean, best
        (lowest) and worst (highest) F, the means of f1..f4 and of the conflicts before
        and after deconfliction, and the mean wall-clock ``stats.runtime_s``.
    """
    groups: dict[tuple, list[dict]] = {}
    for record in records:
        groups.setdefault(group_key(record), []).append(record)
    rows = []
    for key, members in groups.items():
        first = members[0]
        ok = [r for r in members if r.get("status") == "ok"]
        values_f = [r["F"] for r in ok if r.get("F") is not None]
        row = {"scenario": first.get("scenario"), "scenario_key": key[0],
               "solver": first.get("solver") or f"{first.get('upper')}/{first.get('lower')}",
               "upper": key[1], "lower": key[2], "params": first.get("params") or {},
               "time_limit_s": key[4], "runs": len(members), "ok": len(ok),
               "F_mean": _mean(values_f), "F_best": min(values_f) if values_f else None,
               "F_worst": max(values_f) if values_f else None}
        for name in _MEANS:
            row[f"{name}_mean"] = _mean([r.get(name) for r in ok])
        row["runtime_s_mean"] = _mean([(r.get("stats") or {}).get("runtime_s") for r in ok])
        rows.append(row)
    rows.sort(key=lambda r: (str(r["scenario"]), str(r["scenario_key"]), r["solver"],
                             str(r["upper"]), str(r["lower"]),
                             json.dumps(r["params"], sort_keys=True),
                             r["time_limit_s"] if r["time_limit_s"] is not None else -1.0))
    return rows


def _fmt(value, digits: int = 3) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.{digits}f}" if abs(value) < 1e5 else f"{value:.0f}"
    return str(value)


def render_table(rows: list[dict]):
    """The summary rows as a :class:`rich.table.Table`."""
    from rich.table import Table

    table = Table(title="per scenario x solver over seeds (F: lower is better; "
                        "figures over ok runs; conflicts before -> after)")
    headers = [("scenario", "left"), ("solver", "left"), ("params", "left"),
               ("limit s", "right"), ("ok/runs", "right"), ("F mean", "right"),
               ("F best", "right"), ("F worst", "right"), ("f1 uavs", "right"),
               ("f2 m", "right"), ("f3 s", "right"), ("f4 s", "right"),
               ("conflicts", "right"), ("runtime s", "right")]
    for name, justify in headers:
        table.add_column(name, justify=justify)
    for row in rows:
        params = " ".join(f"{k}={v}" for k, v in row["params"].items())
        table.add_row(str(row["scenario"]), row["solver"], params or "-",
                      _fmt(row["time_limit_s"], 0), f"{row['ok']}/{row['runs']}",
                      _fmt(row["F_mean"], 4), _fmt(row["F_best"], 4), _fmt(row["F_worst"], 4),
                      _fmt(row["f1_uavs_mean"], 1), _fmt(row["f2_distance_m_mean"], 0),
                      _fmt(row["f3_makespan_s_mean"], 1), _fmt(row["f4_hold_s_mean"], 1),
                      f"{_fmt(row['conflicts_before_mean'], 1)} -> "
                      f"{_fmt(row['conflicts_after_mean'], 1)}",
                      _fmt(row["runtime_s_mean"], 2))
    return table
