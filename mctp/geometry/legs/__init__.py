"""Flight data between terminals: matrices, leg trajectories, the sparse build and the cache."""
