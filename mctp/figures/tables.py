"""Tables of plans and runs (the paper's Tables 4-6 and a solver comparison) as markdown."""

from __future__ import annotations

from collections.abc import Sequence

#: Columns of :func:`uav_rows` (the paper's Tables 4-6).
UAV_COLUMNS = ("UAV", "flight time (s)", "work time (s)", "hold time (s)", "distance (m)",
               "tasks", "sequence")

#: Columns of :func:`comparison_markdown`: header, summary key, number format.
COMPARISON_COLUMNS = (
    ("case", "scenario", "{}"), ("solver", "solver", "{}"), ("params", "params", "{}"),
    ("limit (s)", "time_limit_s", "{:g}"), ("ok / runs", None, "{}"),
    ("F mean", "F_mean", "{:.4f}"), ("F best", "F_best", "{:.4f}"),
    ("F worst", "F_worst", "{:.4f}"), ("drones", "f1_uavs_mean", "{:.1f}"),
    ("distance (m)", "f2_distance_m_mean", "{:.1f}"),
    ("makespan (s)", "f3_makespan_s_mean", "{:.1f}"), ("hold (s)", "f4_hold_s_mean", "{:.1f}"),
    ("conflicts before", "conflicts_before_mean", "{:.1f}"),
    ("conflicts after", "conflicts_after_mean", "{:.1f}"),
    ("runtime (s)", "runtime_s_mean", "{:.2f}"),
)
_TEXT_COLUMNS = ("scenario", "solver", "params")


def uav_rows(schedule) -> list[dict]:
    """Per drone: flight, work and hold time, distance flown, tasks and the visit sequence.

    Flight time is the time in the air between visits (the timeline less work and
    holds); work time sums the tasks' work (recharges are not work).
    """
    rows = []
    for uav in schedule.uavs:
        waiting = sum(v.work_s + v.hold_s for v in uav.visits[:-1])
        rows.append({"UAV": uav.id, "flight time (s)": uav.end_s - waiting,
                     "work time (s)": sum(v.work_s for v in uav.visits if v.kind == "task"),
                     "hold time (s)": sum(v.hold_s for v in uav.visits),
                     "distance (m)": uav.trajectory.length_m,
                     "tasks": sum(v.kind == "task" for v in uav.visits),
                     "sequence": " ".join(v.node for v in uav.visits)})
    return rows


def markdown_table(headers: Sequence[str], rows: Sequence[Sequence[object]],
                   right: Sequence[bool] | None = None) -> str:
    """A GitHub markdown table; ``right[k]`` right-aligns column ``k`` (numbers)."""
    right = list(right) if right is not None else [False] * len(headers)
    rule = ["---:" if r else "---" for r in right]
    lines = ["| " + " | ".join(headers) + " |", "| " + " | ".join(rule) + " |"]
    for row in rows:
        lines.append("| " + " | ".join(str(c).replace("|", "\\|") for c in row) + " |")
    return "\n".join(lines)


def uav_markdown(schedule) -> str:
    """:func:`uav_rows` as a markdown table, times and distances to 0.01."""
    rows = []
    for r in uav_rows(schedule):
        rows.append([r["UAV"], f"{r['flight time (s)']:.2f}", f"{r['work time (s)']:.0f}",
                     f"{r['hold time (s)']:.1f}", f"{r['distance (m)']:.2f}", r["tasks"],
                     r["sequence"]])
    right = [c not in ("UAV", "sequence") for c in UAV_COLUMNS]
    return markdown_table(UAV_COLUMNS, rows, right)


def comparison_markdown(summary: Sequence[dict]) -> str:
    """Summary rows (:func:`mctp.experiments.report.summary_table`) as a markdown table."""
    rows = []
    for s in summary:
        cells = []
        for _, key, fmt in COMPARISON_COLUMNS:
            value = s.get(key) if key else None
            if key is None:
                cells.append(f"{s.get('ok')} / {s.get('runs')}")
            elif key == "params":
                cells.append(" ".join(f"{k}={v}" for k, v in (value or {}).items()) or "-")
            elif key == "solver":
                cells.append(value or f"{s.get('upper')}/{s.get('lower')}")
            else:
                cells.append("-" if value is None else fmt.format(value))
        rows.append(cells)
    right = [k not in _TEXT_COLUMNS for _, k, _ in COMPARISON_COLUMNS]
    return markdown_table([c[0] for c in COMPARISON_COLUMNS], rows, right)
