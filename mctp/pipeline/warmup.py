"""Compile the GA's and the hold loop's numba kernels on the second core while the
geometry is being built.

On a fresh checkout the first ``mctp solve --upper deap`` (and ``mctp demo``) compiles
three sets of numba kernels one after the other: the geometry's (network, refinement,
smoothing, kinematics), then the GA's (decoder and local search) and, at the end of the
GA's first generation, the hold loop's (the exact conflicts' broad phase and interval
union, :mod:`mctp.geometry.conflicts.exact`), much of the first run's time; the
last two inside the search's time limit. They do not depend on each other, so
:func:`warm_upper_kernels` starts one forked process that runs the GA for a few
generations on a tiny made-up problem of the same types and then the forbidden offsets of
two made-up crossing trajectories, which writes those kernels to numba's on-disk cache
while the parent builds the geometry; when the parent's GA and loop start they load them
instead of compiling.

Nothing here changes a result: the warm-up's problem and plans are thrown away, and if it
has not finished when the parent's GA starts, the parent compiles as it would have
(numba's cache files are written whole, so a half-finished warm-up leaves nothing
behind that the parent could read). A search with a time limit waits for it instead
(:func:`wait_for_warm_up`, called by :func:`mctp.pipeline.bilevel.solve`), so that a first run's
compilation is not charged to the search's time limit.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import sys
import time

from mctp.pipeline.kernels import LOOP_KERNELS
from mctp.solvers.registry import get_upper
from mctp.support.kernel_loading import kernel_modules, kernel_names

#: The GA's cached kernels, as its registry entry names them (``"module:kernel"``).
GA_KERNELS = get_upper("deap").kernels
#: Modules whose cached kernels the warm-up compiles.
UPPER_KERNEL_MODULES = kernel_modules(GA_KERNELS)
#: Kernels that every GA run compiles (the other kernels of those modules serve other
#: callers, or are compiled with these as their callees, so they are not what decides).
UPPER_ENTRY_KERNELS = kernel_names(GA_KERNELS)
#: Modules of the hold loop's kernels (the holding problem's conflicts).
LOOP_KERNEL_MODULES = kernel_modules(LOOP_KERNELS)
#: Kernels that the hold loop's first holding problem compiles.
LOOP_ENTRY_KERNELS = kernel_names(LOOP_KERNELS)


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


def compile_loop_kernels() -> None:
    """The hold loop's kernels: the forbidden offsets of two crossing straight flights,
    through the public entry the holding problem's build uses (the same argument types)."""
    from mctp.domain.types import ConflictRules
    from mctp.geometry.conflicts.exact import forbidden_offsets_many
    from mctp.geometry.flight.trajectory import Trajectory

    east = Trajectory([0.0, 100.0], [[0.0, 0.0, 30.0], [1000.0, 0.0, 30.0]])
    north = Trajectory([0.0, 100.0], [[500.0, -500.0, 30.0], [500.0, 500.0, 30.0]])
    forbidden_offsets_many([(east, north), (north, east)], ConflictRules())


def compile_upper_kernels() -> None:
    """The child: run the GA briefly with each of its crossovers, then the hold loop's
    kernels (output discarded)."""
    with open(os.devnull, "w") as null:
        sys.stdout = sys.stderr = null
        solve = get_upper("deap").load()
        for crossover in ("paper", "routes"):  # routes: the default from 101 to 200 tasks
            solve(tiny_problem(), seed=0, time_limit_s=None,
                  params={"population": 8, "generations": 3, "crossover": crossover})
        compile_loop_kernels()  # needed at the end of the GA's first generation


def warm_upper_kernels(upper: str = "deap"):
    """Start compiling the GA's and the hold loop's kernels in a forked process when some
    are not cached.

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
    from mctp.support.compile_notice import uncompiled_kernels
    from mctp.support.process_pool import fork_pool_allowed

    if upper != "deap" or os.environ.get("MCTP_WARMUP", "1") == "0" or not fork_pool_allowed():
        return None
    try:
        missing = {name.rsplit(".", 1)[1] for name in
                   uncompiled_kernels(UPPER_KERNEL_MODULES + LOOP_KERNEL_MODULES)}
        if not missing & set(UPPER_ENTRY_KERNELS + LOOP_ENTRY_KERNELS):
            return None
    except Exception:  # noqa: BLE001 - a warm-up must never break a run
        return None
    global _process
    process = mp.get_context("fork").Process(target=compile_upper_kernels, name="mctp-warmup",
                                             daemon=True)
    process.start()
    _process = process
    return process


_process = None  # the warm-up started by this process, if any


def wait_for_warm_up() -> float:
    """Wait until the warm-up this process started (if any) has finished; the seconds
    waited (0.0 when none runs)."""
    global _process
    process, _process = _process, None
    if process is None or not process.is_alive():
        return 0.0
    start = time.perf_counter()
    process.join()
    return time.perf_counter() - start
