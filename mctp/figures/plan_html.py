"""The plan in 3D as an interactive HTML page (plotly, optional): rotate, zoom, hover."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mctp.errors import InputError
from mctp.figures.canvas import uav_colours
from mctp.figures.plan_map import plan_summary, show_task_labels, task_owners


def prism_mesh(city) -> tuple[np.ndarray, np.ndarray]:
    """Every building as one triangle mesh: ``(vertices (v, 3), triangles (t, 3))``.

    Walls are two triangles per footprint edge; roofs are the footprint's constrained
    Delaunay triangulation (holes and concave footprints included).
    """
    import shapely

    vertices, triangles = [], []
    offset = 0
    for poly, h in zip(city.footprints, city.heights_m, strict=True):
        ring = np.asarray(poly.exterior.coords)[:-1, :2]
        k = len(ring)
        vertices.append(np.column_stack([ring, np.zeros(k)]))
        vertices.append(np.column_stack([ring, np.full(k, h)]))
        a = np.arange(k)
        b = (a + 1) % k
        triangles.append(np.column_stack([a, b, b + k]) + offset)
        triangles.append(np.column_stack([a, b + k, a + k]) + offset)
        offset += 2 * k
        roof = [np.asarray(t.exterior.coords)[:3, :2]
                for t in shapely.constrained_delaunay_triangles(poly).geoms]
        if roof:
            roof = np.concatenate(roof)
            vertices.append(np.column_stack([roof, np.full(len(roof), h)]))
            triangles.append(np.arange(len(roof)).reshape(-1, 3) + offset)
            offset += len(roof)
    return np.concatenate(vertices), np.concatenate(triangles)


def _css(rgba) -> str:
    r, g, b = (int(round(255 * c)) for c in rgba[:3])
    return f"rgb({r},{g},{b})"


def plan_3d_html(scenario, schedule, path: str | Path, title: str | None = None,
                 include_plotlyjs: bool | str = True, z_exaggeration: float = 2.5,
                 task_labels: bool | None = None) -> Path:
    """Write the plan in 3D as a self-contained interactive HTML page (needs plotly).

    The same content as :func:`mctp.figures.plan_3d.plan_3d_figure`: buildings, each
    drone's trajectory in its colour (hover shows the time), tasks and stations.

    Parameters
    ----------
    scenario
        A :class:`mctp.scenario.definition.Scenario`.
    schedule
        A :class:`mctp.plans.schedule.Schedule`.
    path
        Output ``.html`` file.
    title
        Page title; defaults to the scenario's name and a summary of the plan.
    include_plotlyjs
        ``True`` embeds plotly.js (works offline, about 4 MB); ``"cdn"`` links it.
    z_exaggeration
        Vertical scale against the horizontal one.
    task_labels
        Write each task's id beside it; ``None``: for small plans
        (:func:`mctp.figures.plan_map.show_task_labels`).
    """
    try:
        import plotly.graph_objects as go
    except ImportError:
        raise InputError("an HTML figure needs plotly: pip install 'plotly>=5'") from None
    path = Path(path)
    if path.suffix.lower() != ".html":
        raise InputError(f"{path}: an interactive figure must end in .html")
    city = scenario.city
    xyz, tri = prism_mesh(city)
    traces = [go.Mesh3d(x=xyz[:, 0], y=xyz[:, 1], z=xyz[:, 2], i=tri[:, 0], j=tri[:, 1],
                        k=tri[:, 2], color="rgb(160,165,175)", opacity=0.45, flatshading=True,
                        name=f"buildings ({len(city)})", hoverinfo="skip", showlegend=True)]
    colours = [_css(c) for c in uav_colours(len(schedule.uavs))]
    for uav, colour in zip(schedule.uavs, colours, strict=True):
        t, p = uav.trajectory.t_s, uav.trajectory.xyz_m
        tasks = sum(v.kind == "task" for v in uav.visits)
        traces.append(go.Scatter3d(
            x=p[:, 0], y=p[:, 1], z=p[:, 2], mode="lines", line={"color": colour, "width": 5},
            name=f"{uav.id} ({tasks} tasks)", customdata=t,
            hovertemplate=f"{uav.id}<br>t = %{{customdata:.1f}} s<br>"
                          "(%{x:.0f}, %{y:.0f}, %{z:.0f}) m<extra></extra>"))
    owners = task_owners(schedule)
    txyz = np.array([t.xyz for t in scenario.tasks])
    labels = show_task_labels(task_labels, len(scenario.tasks))
    traces.append(go.Scatter3d(
        x=txyz[:, 0], y=txyz[:, 1], z=txyz[:, 2], mode="markers+text" if labels else "markers",
        texttemplate=[t.id for t in scenario.tasks] if labels else None,
        textposition="bottom center", textfont={"size": 9},
        marker={"size": 4, "color": [colours[owners[t.id]] if t.id in owners else "black"
                                     for t in scenario.tasks], "line": {"width": 1}},
        text=[f"{t.id} (work {t.work_s:g} s)" for t in scenario.tasks], hoverinfo="text",
        name=f"tasks ({len(scenario.tasks)})"))
    sxyz = np.array([s.xyz for s in scenario.stations])
    traces.append(go.Scatter3d(
        x=sxyz[:, 0], y=sxyz[:, 1], z=sxyz[:, 2], mode="markers+text",
        marker={"size": 6, "color": "red", "symbol": "diamond"},
        text=[s.id for s in scenario.stations], textposition="top center",
        name=f"stations ({len(scenario.stations)})"))
    x0, y0, x1, y1 = city.bounds
    top = max(float(city.heights_m.max()), max(float(u.trajectory.xyz_m[:, 2].max())
                                               for u in schedule.uavs) if schedule.uavs else 0)
    span = max(x1 - x0, y1 - y0)
    z_ratio = min(top * 1.1 * z_exaggeration / span, 0.6)
    fig = go.Figure(traces)
    fig.update_layout(
        title=title or f"{scenario.name}: {plan_summary(schedule)}",
        scene={"xaxis": {"title": "x east (m)", "range": [x0, x1]},
               "yaxis": {"title": "y north (m)", "range": [y0, y1]},
               # a short z axis gets few ticks, so that their labels do not stack
               "zaxis": {"title": "z (m)", "range": [0, top * 1.1],
                         "nticks": max(2, min(8, int(z_ratio * 16)))},
               "aspectmode": "manual",
               "aspectratio": {"x": (x1 - x0) / span, "y": (y1 - y0) / span,
                               "z": z_ratio}},
        margin={"l": 0, "r": 0, "t": 40, "b": 0}, legend={"itemsizing": "constant"})
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.write_html(path, include_plotlyjs=include_plotlyjs, full_html=True)
    return path
