"""The city from above: buildings shaded by height, tasks, stations, trajectories."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from mctp.figures.canvas import new_figure, save_figure, uav_colours

#: Task ids are written on the maps by default for plans of at most this many tasks.
TASK_LABELS_MAX = 60


def show_task_labels(task_labels: bool | None, n_tasks: int) -> bool:
    """Whether to write task ids: as asked, or (``None``) for at most
    :data:`TASK_LABELS_MAX` tasks."""
    return n_tasks <= TASK_LABELS_MAX if task_labels is None else bool(task_labels)


def _map_axes(city, width_in: float = 8.5, side_in: float = 0.0):
    """A figure and equal-aspect axes sized to the city's bounds.

    ``side_in`` inches are kept beside the map for a legend.
    """
    x0, y0, x1, y1 = city.bounds
    fig = new_figure(width_in + side_in, 0.72 * width_in * (y1 - y0) / (x1 - x0) + 0.6)
    ax = fig.add_subplot()
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    return fig, ax


def draw_buildings(fig, ax, city, colorbar: bool = True) -> None:
    """Draw the footprints on ``ax``, shaded by roof height (with a colour bar)."""
    from matplotlib.collections import PolyCollection

    polys = [np.asarray(p.exterior.coords) for p in city.footprints]
    coll = PolyCollection(polys, array=np.asarray(city.heights_m), cmap="Greys",
                          edgecolors="0.3", linewidths=0.3, zorder=1)
    coll.set_clim(0, max(1.0, float(city.heights_m.max())) * 1.3)
    ax.add_collection(coll)
    if colorbar:
        fig.colorbar(coll, ax=ax, shrink=0.6, label="building height (m)")


def _draw_stations(ax, stations) -> None:
    sxyz = np.array([s.xyz for s in stations])
    ax.scatter(sxyz[:, 0], sxyz[:, 1], c="red", s=70, marker="^", edgecolors="k",
               linewidths=0.5, zorder=5, label=f"stations ({len(stations)})")
    for s in stations:
        ax.annotate(s.id, s.xyz[:2], fontsize=7, color="darkred", xytext=(4, 3),
                    textcoords="offset points", zorder=6)


def city_map_figure(city, stations: Sequence = (), tasks: Sequence = (),
                    trajectories: Sequence[np.ndarray] = (), title: str | None = None):
    """The city from above with tasks, stations and polylines; a matplotlib Figure.

    Parameters
    ----------
    city
        A :class:`mctp.geometry.city.buildings.City`.
    stations, tasks
        Objects with ``id`` and ``xyz``.
    trajectories
        ``(n, 3)`` polylines to draw.
    title
        Figure title; defaults to the city's name.
    """
    fig, ax = _map_axes(city)
    draw_buildings(fig, ax, city)
    for xyz in trajectories:
        xyz = np.asarray(xyz)
        ax.plot(xyz[:, 0], xyz[:, 1], lw=1.0, alpha=0.8, zorder=2)
    if tasks:
        txyz = np.array([t.xyz for t in tasks])
        sc = ax.scatter(txyz[:, 0], txyz[:, 1], c=txyz[:, 2], cmap="viridis", s=22, marker="o",
                        zorder=3, label=f"tasks ({len(tasks)})")
        fig.colorbar(sc, ax=ax, shrink=0.6, label="task height (m)")
    if stations:
        _draw_stations(ax, stations)
    ax.set_title(title or f"{city.name}: {len(city)} buildings")
    if tasks or stations:
        ax.legend(loc="upper right", fontsize=8)
    return fig


def plot_city_map(city, path: str | Path, stations: Sequence = (), tasks: Sequence = (),
                  trajectories: Sequence[np.ndarray] = (), title: str | None = None) -> Path:
    """Draw the buildings (shaded by height), tasks and stations from above; save as PNG/SVG.

    Parameters
    ----------
    city
        A :class:`mctp.geometry.city.buildings.City`.
    path
        Output file; the suffix picks the format.
    stations, tasks
        Objects with ``id`` and ``xyz``.
    trajectories
        ``(n, 3)`` polylines to draw.
    title
        Figure title; defaults to the city's name.
    """
    return save_figure(city_map_figure(city, stations, tasks, trajectories, title), path,
                       dpi=120)


def task_owners(schedule) -> dict[str, int]:
    """Map each task id to the index (in ``schedule.uavs``) of the drone that serves it."""
    return {v.node: k for k, u in enumerate(schedule.uavs) for v in u.visits
            if v.kind == "task"}


def plan_summary(schedule) -> str:
    """A one-line title: solvers, drones, distance, makespan, holding, conflicts."""
    o, c = schedule.objective, schedule.conflicts
    parts = [f"{schedule.upper}/{schedule.lower}", f"{len(schedule.uavs)} drones"]
    if "f2_distance_m" in o:
        parts.append(f"{o['f2_distance_m']:.0f} m")
    if "f3_makespan_s" in o:
        parts.append(f"makespan {o['f3_makespan_s']:.1f} s")
    if "f4_hold_s" in o:
        parts.append(f"holding {o['f4_hold_s']:.1f} s")
    if "before" in c:
        parts.append(f"conflicts {c['before']} -> {c.get('after', '?')}")
    return ", ".join(parts)


def plan_map_figure(scenario, schedule, title: str | None = None,
                    task_labels: bool | None = None):
    """The plan from above: each drone's trajectory in its colour over the city map.

    Tasks take the colour of the drone that serves them (black when none does);
    stations are red triangles; each trajectory starts at a circle and ends at a square.

    Parameters
    ----------
    scenario
        A :class:`mctp.scenario.definition.Scenario`.
    schedule
        A :class:`mctp.plans.schedule.Schedule`.
    title
        Figure title; defaults to the scenario's name and a summary of the plan.
    task_labels
        Write each task's id beside it; ``None``: for at most :data:`TASK_LABELS_MAX`
        tasks.
    """
    fig, ax = _map_axes(scenario.city, side_in=1.8)
    draw_buildings(fig, ax, scenario.city)
    colours = uav_colours(len(schedule.uavs))
    for uav, colour in zip(schedule.uavs, colours, strict=True):
        xyz = uav.trajectory.xyz_m
        tasks = sum(v.kind == "task" for v in uav.visits)
        ax.plot(xyz[:, 0], xyz[:, 1], color=colour, lw=1.6, alpha=0.9, zorder=3,
                label=f"{uav.id} ({tasks} tasks)")
        ax.plot(*xyz[0, :2], "o", color=colour, ms=9, mfc="none", mew=1.8, zorder=4)
        ax.plot(*xyz[-1, :2], "s", color=colour, ms=11, mfc="none", mew=1.4, zorder=4)
    owners = task_owners(schedule)
    txyz = np.array([t.xyz for t in scenario.tasks])
    tcol = [colours[owners[t.id]] if t.id in owners else (0, 0, 0, 1) for t in scenario.tasks]
    ax.scatter(txyz[:, 0], txyz[:, 1], c=tcol, s=26, marker="o", edgecolors="k",
               linewidths=0.6, zorder=5)
    if show_task_labels(task_labels, len(scenario.tasks)):
        for t in scenario.tasks:
            ax.annotate(t.id, t.xyz[:2], fontsize=6, color="0.15", xytext=(4, -8),
                        textcoords="offset points", zorder=6)
    _draw_stations(ax, scenario.stations)
    ax.set_title(title or f"{scenario.name}: {plan_summary(schedule)}", fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8, frameon=False,
              title="drones (o start, [] end)", title_fontsize=8)
    return fig


def plot_plan_map(scenario, schedule, path: str | Path, title: str | None = None,
                  task_labels: bool | None = None) -> Path:
    """Save :func:`plan_map_figure` to ``path`` (PNG, SVG or PDF by the suffix).

    Parameters
    ----------
    scenario
        A :class:`mctp.scenario.definition.Scenario`.
    schedule
        A :class:`mctp.plans.schedule.Schedule`.
    path
        Output file.
    title
        Figure title.
    task_labels
        See :func:`plan_map_figure`.
    """
    return save_figure(plan_map_figure(scenario, schedule, title, task_labels), path)
