"""State-time figures: what each drone does when, with its conflicts (paper Figs. 14-18).

A plan's "before" picture (the paper's Figs. 14 and 17) is the same plan without its
holds: :func:`schedule_without_holds` takes every hold out of the timeline and the
trajectory, which is exact, as a drone hovers in place while it holds.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from mctp.figures.canvas import new_figure, save_figure, uav_colours

#: Drawn states and their colours.
STATE_COLOURS = {"flying": "#4c8fd6", "working": "#3aa655", "holding": "#f39c12",
                 "recharging": "#9b59b6"}
CONFLICT_COLOUR = "#d62728"
#: The thin line after a drone has landed at its end station.
PARKED_COLOUR = "0.75"

#: Times closer than this (s) are one sample.
_SAME_TIME_S = 1e-9


def _without_intervals(trajectory, cuts: list[tuple[float, float]]):
    """``trajectory`` with each (start, length) span taken out and later samples shifted."""
    from mctp.geometry.flight.trajectory import Trajectory

    t = trajectory.t_s
    shift = np.zeros_like(t)
    for start, length in cuts:
        shift += np.clip(t - start, 0.0, length)
    new_t = t - shift
    keep = np.concatenate(([True], np.diff(new_t) > _SAME_TIME_S))
    return Trajectory(new_t[keep], trajectory.xyz_m[keep])


def schedule_without_holds(schedule):
    """The same plan with every hold removed: the upper level's plan before holding.

    Every visit keeps its node, kind and work time; its hold becomes 0 and every later
    time moves earlier by the holds removed before it. The trajectory loses the hovering
    spans of the holds (the drone is still during a hold, so the rest is unchanged).
    ``objective`` keeps f1 and f2, sets f4 to 0 and f3 to the new makespan, and drops F
    (the evaluator has to rescore it).

    Parameters
    ----------
    schedule
        A :class:`mctp.plans.schedule.Schedule`.

    Returns
    -------
    Schedule
        The schedule without holds, its ``lower`` set to ``"none"``.
    """
    from mctp.plans.schedule import UavSchedule, Visit

    uavs = []
    for uav in schedule.uavs:
        visits, cuts, removed = [], [], 0.0
        for v in uav.visits:
            arrive = v.arrive_s - removed
            if v.depart_s is None:
                visits.append(Visit(v.node, v.kind, arrive, v.work_s, 0.0, None))
                continue
            if v.hold_s > 0.0:
                cuts.append((v.arrive_s + v.work_s, v.hold_s))
            removed += v.hold_s
            visits.append(Visit(v.node, v.kind, arrive, v.work_s, 0.0, v.depart_s - removed))
        uavs.append(UavSchedule(uav.id, tuple(visits),
                                _without_intervals(uav.trajectory, cuts)))
    objective = {k: v for k, v in schedule.objective.items() if k in ("f1_uavs",
                                                                       "f2_distance_m")}
    objective["f3_makespan_s"] = max((u.end_s for u in uavs), default=0.0)
    objective["f4_hold_s"] = 0.0
    conflicts = {"before": schedule.conflicts["before"]} if "before" in schedule.conflicts \
        else {}
    return dataclasses.replace(schedule, lower="none", uavs=tuple(uavs), objective=objective,
                               conflicts=conflicts)


def state_spans(uav) -> dict[str, list[tuple[float, float]]]:
    """Each state's ``(start, duration)`` spans of a drone, for ``broken_barh``.

    ``flying`` from a departure to the next arrival; ``working`` the work time at a task;
    ``recharging`` the battery swap at a station in the middle of the route; ``holding``
    the hold after a visit (before take-off included).
    """
    spans: dict[str, list[tuple[float, float]]] = {k: [] for k in STATE_COLOURS}
    visits = uav.visits
    for k, v in enumerate(visits):
        if v.depart_s is None:
            continue
        if v.work_s > 0.0:
            state = "working" if v.kind == "task" else "recharging"
            spans[state].append((v.arrive_s, v.work_s))
        if v.hold_s > 0.0:
            spans["holding"].append((v.arrive_s + v.work_s, v.hold_s))
        if k + 1 < len(visits):
            spans["flying"].append((v.depart_s, visits[k + 1].arrive_s - v.depart_s))
    return spans


def _conflicts_of(scenario, schedule, conflicts):
    if conflicts is not None:
        return tuple(getattr(conflicts, "conflicts", conflicts))
    from mctp.geometry.conflicts.offsets import conflict_report
    from mctp.plans.schedule import timelines

    return conflict_report(timelines(schedule), scenario.conflicts).conflicts


def _draw_panel(ax, schedule, conflicts, title: str, horizon: float) -> None:
    """One state-time panel: a bar per drone, its states, its conflicts."""
    n = len(schedule.uavs)
    colours = uav_colours(n)
    row = {u.id: k for k, u in enumerate(schedule.uavs)}
    height = 0.6
    min_width = 0.004 * horizon
    for k, uav in enumerate(schedule.uavs):
        y = n - 1 - k
        for state, spans in state_spans(uav).items():
            if spans:
                coll = ax.broken_barh(spans, (y - height / 2, height),
                                      facecolors=STATE_COLOURS[state], edgecolor="white",
                                      linewidth=0.4)
                coll.set_gid(f"{uav.id}:{state}")
        ax.plot([uav.end_s], [y], marker="|", color="k", ms=9)
        ax.broken_barh([(uav.end_s, max(horizon - uav.end_s, 0.0))], (y - 0.06, 0.12),
                       facecolors=PARKED_COLOUR, linewidth=0)
        short = [t0 + h / 2 for t0, h in state_spans(uav)["holding"] if h < min_width]
        if short:
            ax.plot(short, [y + height / 2 + 0.12] * len(short), "v", ms=6,
                    color=STATE_COLOURS["holding"], mec="k", mew=0.5, zorder=4)
    labels: list[tuple[float, int, object]] = []  # (time, row, text) of each label
    for c_k, c in enumerate(conflicts, start=1):
        rows = [n - 1 - row[c.uav_a], n - 1 - row[c.uav_b]]
        width = max(c.t_end_s - c.t_start_s, min_width)
        start = 0.5 * (c.t_start_s + c.t_end_s) - width / 2
        for y in rows:
            ax.add_patch(_conflict_box(start, y - height / 2 - 0.08, width, height + 0.16))
        ax.plot([c.t_closest_s] * 2, rows, color=CONFLICT_COLOUR, lw=1.2, ls="--", zorder=4)
        near = [t for x, y, t in labels if y == max(rows) and abs(x - c.t_closest_s)
                < 6 * min_width]
        if near:  # conflicts this close share one label: "C1,2"
            near[0].set_text(f"{near[0].get_text()},{c_k}")
            continue
        text = ax.annotate(f"C{c_k}", (c.t_closest_s, max(rows) + height / 2 + 0.1),
                           ha="center", va="bottom", fontsize=7, color=CONFLICT_COLOUR,
                           fontweight="bold")
        labels.append((c.t_closest_s, max(rows), text))
    ax.set_yticks(range(n), [u.id for u in reversed(schedule.uavs)])
    for label, colour in zip(ax.get_yticklabels(), reversed(colours), strict=True):
        label.set_color(colour)
        label.set_fontweight("bold")
    ax.set_ylim(-0.7, n - 0.1)
    ax.set_xlim(0.0, horizon)
    ax.grid(axis="x", color="0.85", lw=0.6)
    ax.set_axisbelow(True)
    ax.set_title(f"{title}: {len(conflicts)} conflict(s)", fontsize=10, loc="left")


def _conflict_box(x: float, y: float, width: float, height: float):
    from matplotlib.patches import Rectangle

    return Rectangle((x, y), width, height, facecolor=(0.84, 0.15, 0.16, 0.25),
                     edgecolor=CONFLICT_COLOUR, lw=1.3, zorder=3)


def state_time_figure(scenario, schedule, conflicts=None, before=None, before_conflicts=None,
                      title: str | None = None):
    """Per drone a bar over time: flying, working, holding, recharging; conflicts in red.

    After its landing at the end station a drone's bar goes on as a thin grey line (it
    still occupies the station).

    With ``before`` (the plan without holds, see :func:`schedule_without_holds`) the
    figure has two panels, before and after holding, on one time axis (the paper's
    Figs. 14 and 15, 17 and 18). Each conflict is a red box on both drones' bars over its
    time, joined by a dashed line at the closest approach and numbered.

    Parameters
    ----------
    scenario
        A :class:`mctp.scenario.definition.Scenario` (its conflict rules).
    schedule
        A :class:`mctp.plans.schedule.Schedule`.
    conflicts, before_conflicts
        A :class:`~mctp.geometry.conflicts.report.ConflictReport` or sequence of
        conflicts of ``schedule`` / ``before``; found here when not given.
    before
        The schedule before holding, for a second panel.
    title
        Figure title.
    """
    from matplotlib.patches import Patch

    panels = [("after holding" if before is not None else schedule_label(schedule), schedule,
               _conflicts_of(scenario, schedule, conflicts))]
    if before is not None:
        panels.insert(0, ("before holding", before,
                          _conflicts_of(scenario, before, before_conflicts)))
    horizon = max(u.end_s for _, s, _ in panels for u in s.uavs) * 1.03 if schedule.uavs \
        else 1.0
    n = max(len(s.uavs) for _, s, _ in panels)
    fig = new_figure(11.0, 0.9 + len(panels) * (0.8 + 0.32 * n))
    axes = fig.subplots(len(panels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, (label, sched, found) in zip(axes, panels, strict=True):
        _draw_panel(ax, sched, found, label, horizon)
        ax.set_ylabel("drone")
    axes[-1].set_xlabel("time (s)")
    from matplotlib.lines import Line2D

    handles = [Patch(facecolor=c, label=s) for s, c in STATE_COLOURS.items()]
    handles.append(Line2D([], [], ls="", marker="v", color=STATE_COLOURS["holding"], mec="k",
                          mew=0.5, label="short hold"))
    handles.append(Line2D([], [], color=PARKED_COLOUR, lw=3, label="landed"))
    handles.append(Patch(facecolor=(0.84, 0.15, 0.16, 0.25), edgecolor=CONFLICT_COLOUR,
                         label="conflict"))
    fig.legend(handles=handles, loc="outside upper right", ncol=len(handles), fontsize=8,
               frameon=False)
    fig.suptitle(title or f"{scenario.name}: state-time graph", fontsize=11, x=0.01,
                 ha="left")
    return fig


def schedule_label(schedule) -> str:
    """``"deap/highs, seed 4"``: which solvers made the plan."""
    seed = "" if schedule.seed is None else f", seed {schedule.seed}"
    return f"{schedule.upper}/{schedule.lower}{seed}"


def plot_state_time(scenario, schedule, path: str | Path, conflicts=None, before=None,
                    before_conflicts=None, title: str | None = None) -> Path:
    """Save :func:`state_time_figure` to ``path`` (PNG, SVG or PDF by the suffix).

    Parameters
    ----------
    scenario
        A :class:`mctp.scenario.definition.Scenario`.
    schedule
        A :class:`mctp.plans.schedule.Schedule`.
    path
        Output file.
    conflicts, before, before_conflicts, title
        As in :func:`state_time_figure`.
    """
    return save_figure(state_time_figure(scenario, schedule, conflicts, before,
                                         before_conflicts, title), path)
