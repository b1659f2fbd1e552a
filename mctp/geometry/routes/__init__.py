"""Shortest-time routes on the control network, their refinement and search limits."""
