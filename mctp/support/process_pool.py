"""When the geometry may build on forked worker processes.

Legs and routes are built on a ``fork`` pool (the workers share the route table and the
city with the parent, copy-on-write). Forking is skipped where it is unsafe or refused:
without the ``fork`` start method, inside a daemonic process (a pool worker, which may
not have children) and off the main thread (forking a multi-threaded process, as a Dask
worker is, can deadlock the child). Before a fork, the background loading of cached
kernels (:mod:`mctp.support.kernel_loading`) is waited for: a child forked while that thread
holds numba's compiler lock would wait on it for ever.
"""

from __future__ import annotations

import multiprocessing as mp
import threading


def fork_pool_allowed() -> bool:
    """Whether this process may start a ``fork`` pool of workers (when it may, once the
    background kernel loading, if any, has finished)."""
    from mctp.support.kernel_loading import wait_for_loading

    allowed = ("fork" in mp.get_all_start_methods() and not mp.current_process().daemon
               and threading.current_thread() is threading.main_thread())
    if allowed:
        wait_for_loading()
    return allowed
