"""Figures: the city from above with its tasks, stations and any trajectories."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np


def plot_city_map(city, path: str | Path, stations: Sequence = (), tasks: Sequence = (),
                  trajectories: Sequence[np.ndarray] = (), title: str | None = None) -> Path:
    """Draw the buildings (shaded by height), tasks and stations from above; save as PNG/SVG.

    Parameters
    ----------
    city
        A :class:`mctp.geometry.city.City`.
    path
        Output file; the suffix picks the format.
    stations, tasks
        Objects with ``id`` and ``xyz``.
    trajectories
        ``(n, 3)`` polylines to draw.
    title
        Figure title; defaults to the city's name.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import PolyCollection

    fig, ax = plt.subplots(figsize=(8, 8 * (city.bounds[3] - city.bounds[1])
                                    / (city.bounds[2] - city.bounds[0]) + 0.6))
    polys = [np.asarray(p.exterior.coords) for p in city.footprints]
    coll = PolyCollection(polys, array=np.asarray(city.heights_m), cmap="Greys",
                          edgecolors="0.3", linewidths=0.3)
    coll.set_clim(0, max(1.0, float(city.heights_m.max())) * 1.3)
    ax.add_collection(coll)
    fig.colorbar(coll, ax=ax, shrink=0.6, label="building height (m)")
    for xyz in trajectories:
        xyz = np.asarray(xyz)
        ax.plot(xyz[:, 0], xyz[:, 1], lw=1.0, alpha=0.8)
    if tasks:
        txyz = np.array([t.xyz for t in tasks])
        sc = ax.scatter(txyz[:, 0], txyz[:, 1], c=txyz[:, 2], cmap="viridis", s=22, marker="o",
                        zorder=3, label=f"tasks ({len(tasks)})")
        fig.colorbar(sc, ax=ax, shrink=0.6, label="task height (m)")
    if stations:
        sxyz = np.array([s.xyz for s in stations])
        ax.scatter(sxyz[:, 0], sxyz[:, 1], c="red", s=70, marker="^", zorder=4,
                   label=f"stations ({len(stations)})")
        for s in stations:
            ax.annotate(s.id, s.xyz[:2], fontsize=7, color="red", xytext=(3, 3),
                        textcoords="offset points")
    x0, y0, x1, y1 = city.bounds
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x east (m)")
    ax.set_ylabel("y north (m)")
    ax.set_title(title or f"{city.name}: {len(city)} buildings")
    if tasks or stations:
        ax.legend(loc="upper right", fontsize=8)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path
