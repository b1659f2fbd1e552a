"""Figures of cities, plans, state-time graphs, convergence and solver comparisons.

Every figure is a function of data objects (a scenario, a schedule, result records);
none solves anything. ``*_figure`` functions return a :class:`matplotlib.figure.Figure`;
``plot_*`` functions save it (PNG, SVG or PDF by the suffix) and return the path.
matplotlib is imported when a figure is drawn, not when this package is;
:func:`plan_3d_html` writes an interactive page with plotly (optional).
"""

from mctp.figures.canvas import save_figure, uav_colours
from mctp.figures.comparison import plot_solver_comparison, solver_comparison_figure
from mctp.figures.convergence import convergence_figure, plot_convergence
from mctp.figures.plan_3d import plan_3d_figure, plot_plan_3d
from mctp.figures.plan_html import plan_3d_html
from mctp.figures.plan_map import (
    city_map_figure,
    plan_map_figure,
    plot_city_map,
    plot_plan_map,
)
from mctp.figures.records import best_runs, read_runs
from mctp.figures.state_time import plot_state_time, schedule_without_holds, state_time_figure

__all__ = [
    "best_runs",
    "city_map_figure",
    "convergence_figure",
    "plan_3d_figure",
    "plan_3d_html",
    "plan_map_figure",
    "plot_city_map",
    "plot_convergence",
    "plot_plan_3d",
    "plot_plan_map",
    "plot_solver_comparison",
    "plot_state_time",
    "read_runs",
    "save_figure",
    "schedule_without_holds",
    "solver_comparison_figure",
    "state_time_figure",
    "uav_colours",
]
