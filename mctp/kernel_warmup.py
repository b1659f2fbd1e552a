"""Compile the GA's numba kernels on the second core while the geometry is being built.

On a fresh checkout the first ``mctp solve --upper deap`` (and ``mctp demo``) compiles two
sets of numba kernels one after the other: the geometry's (network, refinement,
smoothing, kinematics) and then the GA's (decoder and local search), about half of the
first run's time. They do not depend on each other, so :func:`warm_upper_kernels` starts
one forked process that runs the GA for a few generations on a tiny made-up problem of
the same types, which writes the GA's kernels to numba's on-disk cache while the parent
builds the geometry; when the parent's GA starts it loads them instead of compiling.

Nothing here changes a result: the warm-up's problem and plans are thrown away, and if it
has not finished when the parent's GA starts, the parent compiles as it would have
(numba's cache files are written whole, so a half-finished warm-up leaves nothing
behind that the parent could read).
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys

#: Modules whose cached kernels the warm-up compiles.
UPPER_KERNEL_MODULES = ("mctp.solvers.upper.decoder", "mctp.solvers.upper.local_search",
                        "mctp.solvers.upper.route_crossover")
#: Kernels that every GA run compiles (some of those modules' kernels serve other callers
#: and may never be compiled by a GA run, so they are not what decides).
UPPER_ENTRY_KERNELS = ("decode_rows", "improve_chromosome", "fleet_local_search",
                       "route_exchange")


def tiny_problem():
    """Three stations and eight tasks on a line, with recharging (every kernel runs)."""
    import numpy as np

    from mctp.models.upper import AllocationProblem

    n = 11
    x = np.concatenate([[0.0, 500.0, 1000.0], np.linspace(50.0, 950.0, 8)])
    distance = np.abs(x[:, None] - x[None, :]) + 10.0 * (1 - np.eye(n))
    time = distance / 10.0
    return AllocationProblem(station_ids=("s1", "s2", "s3"),
                             task_ids=tuple(f"i{k}" for k in range(1, 9)),
                             distance_m=distance, time_s=time, work_s=np.full(8, 20.0),
                             endurance_s=300.0, swap_s=30.0)


def compile_upper_kernels() -> None:
    """The child: run the GA briefly with each of its crossovers (output discarded)."""
    with open(os.devnull, "w") as null:
        sys.stdout = sys.stderr = null
        from mctp.solvers.registry import get_upper

        solve = get_upper("deap").load()
        for crossover in ("paper", "routes"):  # routes: the default from 101 to 200 tasks
            solve(tiny_problem(), seed=0, time_limit_s=None,
                  params={"population": 8, "generations": 3, "crossover": crossover})


def warm_upper_kernels(upper: str = "deap"):
    """Start compiling the GA's kernels in a forked process when they are not cached.

    Parameters
    ----------
    upper
        The upper backend about to run; only ``"deap"`` has kernels to warm.

    Returns
    -------
    multiprocessing.Process or None
        The warm-up process (a daemon: it ends with the parent at the latest), or
        ``None`` when there is nothing to compile, no ``fork`` pool may be started, or
        the environment sets ``MCTP_WARMUP=0`` (the test suite does, so that its many
        in-process solves do not each start one).
    """
    from mctp.geometry.compile_notice import uncompiled_kernels
    from mctp.geometry.process_pool import fork_pool_allowed

    if upper != "deap" or os.environ.get("MCTP_WARMUP", "1") == "0" or not fork_pool_allowed():
        return None
    try:
        missing = uncompiled_kernels(UPPER_KERNEL_MODULES)
        if not any(name.rsplit(".", 1)[1] in UPPER_ENTRY_KERNELS for name in missing):
            return None
    except Exception:  # noqa: BLE001 - a warm-up must never break a run
        return None
    process = mp.get_context("fork").Process(target=compile_upper_kernels, name="mctp-warmup",
                                             daemon=True)
    process.start()
    return process
