"""Read-only numpy arrays for the frozen problem data."""

from __future__ import annotations

import numpy as np


def read_only(values, dtype=float) -> np.ndarray:
    """A copy of ``values`` as a numpy array that cannot be written to."""
    out = np.array(values, dtype=dtype)
    out.setflags(write=False)
    return out
