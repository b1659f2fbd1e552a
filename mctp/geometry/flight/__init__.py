"""Flight along a route: kinematic limits, corner smoothing, time-optimal trajectories."""
