"""Figures (kept for ``from mctp.plotting import plot_city_map``); see :mod:`mctp.figures`."""

from mctp.figures import (
    plot_city_map,
    plot_convergence,
    plot_plan_3d,
    plot_plan_map,
    plot_solver_comparison,
    plot_state_time,
)

__all__ = ["plot_city_map", "plot_convergence", "plot_plan_3d", "plot_plan_map",
           "plot_solver_comparison", "plot_state_time"]
