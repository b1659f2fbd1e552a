"""The control network: control points around the buildings and collision-free links."""
