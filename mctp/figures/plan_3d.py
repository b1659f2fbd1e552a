"""The plan in 3D: buildings as prisms, each drone's trajectory, tasks and stations."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mctp.figures.canvas import new_figure, save_figure, uav_colours
from mctp.figures.plan_map import plan_summary, show_task_labels, task_owners

#: Fewest and most ticks on an axis of the 3D view.
MIN_TICKS, MAX_TICKS = 2, 8


def _visible_tick_labels(axis, renderer) -> list:
    lo, hi = sorted(axis.get_view_interval())
    span = hi - lo
    out = []
    for tick in axis.get_major_ticks():
        label = tick.label1
        loc = tick.get_loc()
        if (label.get_visible() and label.get_text() and loc is not None
                and lo - 1e-9 * span <= loc <= hi + 1e-9 * span):
            out.append(label.get_window_extent(renderer))
    return out


def tick_labels_overlap(axis, renderer) -> bool:
    """True when two drawn tick labels of ``axis`` overlap on the canvas."""
    boxes = _visible_tick_labels(axis, renderer)
    return any(a.overlaps(b) for k, a in enumerate(boxes) for b in boxes[k + 1:])


def thin_ticks(fig, ax) -> None:
    """Give each axis of the 3D ``ax`` as many ticks as fit without overlapping labels.

    A height drawn to scale makes the z axis short on the page, and matplotlib's default
    ticks then stack their labels into an unreadable column; the ticks are thinned until
    the rendered label boxes are apart.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.ticker import MaxNLocator

    canvas = fig.canvas if isinstance(fig.canvas, FigureCanvasAgg) else FigureCanvasAgg(fig)
    canvas.draw()  # the layout and the view's projection, once
    renderer = canvas.get_renderer()
    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        for nbins in range(MAX_TICKS, MIN_TICKS - 1, -1):
            axis.set_major_locator(MaxNLocator(nbins=nbins, min_n_ticks=1))
            axis.draw(renderer)  # places this axis's tick labels (not the buildings)
            if not tick_labels_overlap(axis, renderer):
                break
        else:
            axis.set_major_locator(MaxNLocator(nbins=1, min_n_ticks=1))


def prism_faces(city) -> list[np.ndarray]:
    """Walls and roofs of every building as ``(k, 3)`` polygons (ground faces left out)."""
    faces = []
    for poly, h in zip(city.footprints, city.heights_m, strict=True):
        ring = np.asarray(poly.exterior.coords)[:, :2]
        roof = np.column_stack([ring, np.full(len(ring), h)])
        faces.append(roof)
        for a, b in zip(ring[:-1], ring[1:], strict=True):
            faces.append(np.array([[a[0], a[1], 0.0], [b[0], b[1], 0.0],
                                   [b[0], b[1], h], [a[0], a[1], h]]))
    return faces


def plan_3d_figure(scenario, schedule, title: str | None = None, elev: float = 32.0,
                   azim: float = -58.0, z_exaggeration: float = 2.5,
                   task_labels: bool | None = None):
    """The city in 3D with each drone's trajectory in its own colour (paper Figs. 13, 16, 19).

    Buildings are translucent grey prisms; tasks take the colour of the drone that serves
    them; stations are red triangles on their roofs. Trajectories are drawn above the
    buildings in the painter's order, so that they stay visible between them.

    Parameters
    ----------
    scenario
        A :class:`mctp.scenario.definition.Scenario`.
    schedule
        A :class:`mctp.plans.schedule.Schedule`.
    title
        Figure title; defaults to the scenario's name and a summary of the plan.
    elev, azim
        View angles (degrees).
    z_exaggeration
        Vertical scale against the horizontal one, so that heights read (1: to scale).
    task_labels
        Write each task's id beside it; ``None``: for small plans
        (:func:`mctp.figures.plan_map.show_task_labels`).
    """
    fig = new_figure(10.0, 8.0)  # matplotlib first: mplot3d imported first fails circularly
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    city = scenario.city
    ax = fig.add_subplot(projection="3d")
    ax.computed_zorder = False
    faces = prism_faces(city)
    ax.add_collection3d(Poly3DCollection(faces, facecolors=(0.62, 0.64, 0.68, 0.45),
                                         edgecolors=(0.25, 0.25, 0.3, 0.6), linewidths=0.3,
                                         zorder=1))
    colours = uav_colours(len(schedule.uavs))
    top = float(city.heights_m.max())
    for uav, colour in zip(schedule.uavs, colours, strict=True):
        xyz = uav.trajectory.xyz_m
        top = max(top, float(xyz[:, 2].max()))
        tasks = sum(v.kind == "task" for v in uav.visits)
        ax.plot(xyz[:, 0], xyz[:, 1], xyz[:, 2], color=colour, lw=1.5, zorder=3,
                label=f"{uav.id} ({tasks} tasks)")
    owners = task_owners(schedule)
    txyz = np.array([t.xyz for t in scenario.tasks])
    tcol = [colours[owners[t.id]] if t.id in owners else (0, 0, 0, 1) for t in scenario.tasks]
    ax.scatter(txyz[:, 0], txyz[:, 1], txyz[:, 2], c=tcol, s=22, edgecolors="k",
               linewidths=0.5, depthshade=False, zorder=4)
    if show_task_labels(task_labels, len(scenario.tasks)):
        for t in scenario.tasks:
            ax.text(t.xyz[0], t.xyz[1], t.xyz[2] + 0.03 * top, t.id, fontsize=6, color="0.15",
                    zorder=6)
    sxyz = np.array([s.xyz for s in scenario.stations])
    ax.scatter(sxyz[:, 0], sxyz[:, 1], sxyz[:, 2], c="red", s=70, marker="^",
               edgecolors="k", linewidths=0.5, depthshade=False, zorder=5,
               label=f"stations ({len(scenario.stations)})")
    for s in scenario.stations:
        ax.text(s.xyz[0], s.xyz[1], s.xyz[2] + 0.06 * top, s.id, fontsize=7,
                color="darkred", zorder=6)
    x0, y0, x1, y1 = city.bounds
    z1 = top * 1.1
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_zlim(0.0, z1)
    ax.set_box_aspect((x1 - x0, y1 - y0, min(z1 * z_exaggeration, 0.6 * (x1 - x0))))
    ax.view_init(elev=elev, azim=azim)
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_zlabel("z (m)")
    ax.set_title(title or f"{scenario.name}: {plan_summary(schedule)}", fontsize=10)
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 0.95), fontsize=8, frameon=False)
    thin_ticks(fig, ax)
    return fig


def plot_plan_3d(scenario, schedule, path: str | Path, title: str | None = None,
                 **view) -> Path:
    """Save :func:`plan_3d_figure` to ``path`` (PNG, SVG or PDF by the suffix).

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
    **view
        ``elev``, ``azim``, ``z_exaggeration``, ``task_labels`` of :func:`plan_3d_figure`.
    """
    return save_figure(plan_3d_figure(scenario, schedule, title, **view), path)
