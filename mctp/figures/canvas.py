"""Figures without pyplot: a new matplotlib ``Figure``, drone colours, saving by suffix.

Figures are built as :class:`matplotlib.figure.Figure` objects, never through
``pyplot``, so that they render headless (Agg for PNG, the SVG backend for SVG) and do
not touch the backend or state of an interactive session such as a notebook.
"""

from __future__ import annotations

from pathlib import Path

from mctp.errors import InputError

#: Output formats, picked by the file suffix.
FIGURE_SUFFIXES = (".png", ".svg", ".pdf")


def new_figure(width_in: float, height_in: float):
    """Return an empty :class:`matplotlib.figure.Figure` of the given size in inches."""
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), layout="constrained")


def uav_colours(n: int) -> list[tuple[float, float, float, float]]:
    """``n`` distinct RGBA colours, one per drone, the same in every figure."""
    from matplotlib import colormaps

    if n <= 10:
        cmap, count = colormaps["tab10"], 10
    elif n <= 20:
        cmap, count = colormaps["tab20"], 20
    else:
        cmap, count = colormaps["hsv"], n + 1
    return [cmap(k / count if count > 20 else k) for k in range(n)]


def check_figure_path(path: str | Path) -> Path:
    """Return ``path`` as a Path; raise :class:`InputError` for an unknown suffix."""
    path = Path(path)
    if path.suffix.lower() not in FIGURE_SUFFIXES:
        raise InputError(f"{path}: figure file must end in {', '.join(FIGURE_SUFFIXES)}")
    return path


def save_figure(fig, path: str | Path, dpi: int = 130) -> Path:
    """Write ``fig`` to ``path`` (PNG, SVG or PDF by the suffix) and return the path.

    Parameters
    ----------
    fig
        A :class:`matplotlib.figure.Figure`.
    path
        Output file; its folder is created.
    dpi
        Resolution of raster output.
    """
    path = check_figure_path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi, format=path.suffix[1:].lower())
    return path
