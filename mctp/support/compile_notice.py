"""Say on the terminal when numba is about to compile the geometry kernels (first run).

numba compiles every ``@njit(cache=True)`` function on its first call and keeps the
machine code beside the module (``__pycache__/*.nbi``, ``*.nbc``); a fresh checkout, or
a changed kernel, compiles again. :func:`announce_compilation` looks for those index
files and, when some are missing and stderr is a terminal, prints one line so that a
silent minute is not mistaken for a hang.
"""

from __future__ import annotations

import importlib
import os
import sys

_announced = False


def uncompiled_kernels(modules) -> list[str]:
    """Names of the cached numba kernels of ``modules`` that have no cache index yet."""
    missing = []
    for name in modules:
        module = importlib.import_module(name)
        for attr, value in vars(module).items():
            cache = getattr(value, "_cache", None)
            path = getattr(getattr(cache, "_cache_file", None), "_index_path", None)
            if path is not None and not os.path.exists(path):
                missing.append(f"{name}.{attr}")
    return missing


def announce_compilation(modules, enabled: bool = True) -> bool:
    """Print a one-line notice on stderr when kernels of ``modules`` (the geometry's:
    :data:`mctp.geometry.legs.kernels.KERNEL_MODULES`) will compile; whether it did."""
    global _announced
    if _announced or not enabled or not sys.stderr.isatty():
        return False
    try:
        missing = uncompiled_kernels(modules)
    except Exception:  # noqa: BLE001 - a notice must never break a run
        return False
    if not missing:
        return False
    _announced = True
    sys.stderr.write(f"compiling {len(missing)} numba geometry kernels (first run only, "
                     f"cached in __pycache__; this can take a minute) ...\n")
    sys.stderr.flush()
    return True
