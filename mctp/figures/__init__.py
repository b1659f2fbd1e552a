"""Figures of cities, plans, state-time graphs, convergence and solver comparisons."""
