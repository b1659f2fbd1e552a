"""Conflicts between drones: exact forbidden offsets, the paper's grid, plan reports."""
