"""What the commands print: the rich console, JSON lines, and the report of a timed plan."""

from __future__ import annotations

import json
import sys


def console():
    """A rich console on stdout (imported on use: ``mctp --help`` stays fast) whose closed
    output pipe ends the command quietly (:func:`mctp.cli.guards.console`)."""
    from mctp.cli.guards import console as pipe_console

    return pipe_console()


def dump_json(obj: object) -> None:
    """Print ``obj`` as one JSON line on stdout."""
    sys.stdout.write(json.dumps(obj) + "\n")


def stage_line(stats: dict) -> str:
    """``stage times: network 9.1 s, ...`` from a plan's ``stats`` ('' when it has none)."""
    names = (("network_s", "network"), ("routes_s", "routes"), ("legs_s", "legs"),
             ("upper_s", "upper level"), ("lower_s", "lower level"))
    parts = [f"{label} {stats[key]:.2f} s" for key, label in names
             if isinstance(stats.get(key), (int, float))]
    if not parts:
        return ""
    cache = stats.get("geometry_cache")
    where = f" (geometry cache {cache})" if cache in ("hit", "miss") else ""
    return "stage times: " + ", ".join(parts) + where


def report_plan(scenario, schedule, title: str, output) -> int:
    """Print the per-drone table (paper Table 4), conflicts and scores; the exit code."""
    from rich.table import Table

    from mctp.figures.tables import uav_rows
    from mctp.plans.schedule import solver_records

    out = console()
    table = Table(title=f"{scenario.name}: {title}")
    rows = uav_rows(schedule)
    for col in rows[0] if rows else ():
        table.add_column(col, justify="left" if col in ("UAV", "sequence") else "right")
    for row in rows:
        table.add_row(*(f"{v:.1f}" if isinstance(v, float) else str(v) for v in row.values()))
    out.print(table)
    o, c, st = schedule.objective, schedule.conflicts, schedule.stats
    upper, lower = solver_records(st)
    grid = (f" (the {scenario.conflicts.dt_s:g} s grid sees {c['grid_before']} before, "
            f"{c['grid_after']} after)" if "grid_before" in c else "")
    out.print(f"conflicts before holding: {c['before']}, after: {c['after']}{grid}")
    if lower is not None:
        gap = "" if lower.get("gap") is None else f", gap {lower['gap']:.2%}"
        out.print(f"lower level: {lower['status']} in {lower['runtime_s']:.2f} s "
                  f"({lower['extras'].get('disjunctions')} disjunctions{gap})")
    out.print(f"F = {o['F']:.4f}: f1 {o['f1_uavs']} drones, f2 {o['f2_distance_m']:.1f} m, "
              f"f3 {o['f3_makespan_s']:.1f} s makespan, f4 {o['f4_hold_s']:.1f} s holding; "
              f"status {upper['status']}"
              + (f", upper level {upper['runtime_s']:.2f} s"
                 if upper.get("runtime_s") is not None else "") + f" -> {output}")
    stages = stage_line(st)
    if stages:
        out.print(stages)
    if not st["feasible"]:
        out.print("[red]infeasible:[/] " + "; ".join(st["violations"]))
        return 1
    return 0
