"""Load cached numba kernels on a background thread while the geometry's workers run.

Loading a kernel from numba's on-disk cache is serial work in the process that calls it
first, paid at the start of the search while the second core idles. While the flight
data is built on forked workers the parent only waits for them, so
:func:`while_workers_run` spends that wait loading what was asked for with
:func:`load_later` (:func:`mctp.pipeline.bilevel.solve`, the demo and the experiment
runner ask for their backends' modules and kernels,
:func:`mctp.pipeline.bilevel.solve_modules`): the work moves from a serial stretch into
one that already keeps both cores busy, and the search finds its kernels loaded.
:func:`load_now` starts at once (the legs' kernels, while the flight data's searches are
prepared).

Only kernels with a valid cache entry for this machine are loaded (a stale or missing
entry is left to the first call, which compiles as before), so nothing here compiles or
changes a result. A fork while the thread holds numba's compiler lock would leave the
child a lock that nobody releases: :func:`wait_for_loading` is called before every fork
(:func:`mctp.support.process_pool.fork_pool_allowed`), and at exit.
"""

from __future__ import annotations

import atexit
import importlib
import threading
import time
from contextlib import contextmanager, suppress

_requested: list[str] = []  # what the next worker phase loads (see load_later)
_loaded: set[str] = set()
_thread: threading.Thread | None = None


def load_later(names) -> None:
    """Ask for ``names`` to be loaded during the next :func:`while_workers_run` phase (at
    most once each): ``"module"`` is imported, ``"module:kernel"`` has its cached
    signatures loaded (:func:`load_cached_kernel`); :func:`mctp.pipeline.bilevel.solve_modules`
    names what a solve needs."""
    for name in names:
        if name not in _loaded and name not in _requested:
            _requested.append(name)


def kernel_modules(names) -> tuple[str, ...]:
    """The modules of ``"module:kernel"`` ``names``, in order, each once."""
    return tuple(dict.fromkeys(name.partition(":")[0] for name in names))


def kernel_names(names) -> tuple[str, ...]:
    """The kernels of ``"module:kernel"`` ``names`` without their modules."""
    return tuple(name.partition(":")[2] for name in names)


def load_cached_kernel(kernel) -> int:
    """Load every signature of the ``cache=True`` numba ``kernel`` that numba's cache
    holds for this machine and its code (nothing compiles); how many were loaded."""
    cache = kernel._cache
    codegen = kernel.targetctx.codegen()
    loaded = 0
    for key in cache._cache_file._load_index():  # {} when the index is stale
        sig = key[0]
        if cache._index_key(sig, codegen) == key and sig not in kernel.overloads:
            kernel.compile(sig)
            loaded += 1
    return loaded


def _load(names: list[str]) -> None:
    """Import each ``module`` and load each ``module:kernel`` of ``names``."""
    for name in names:
        module, _, kernel = name.partition(":")
        with suppress(Exception):  # loading ahead must never break a run
            found = importlib.import_module(module)
            if kernel:
                load_cached_kernel(getattr(found, kernel))


def load_now(names) -> None:
    """Load ``names`` (as in :func:`load_later`, those not asked for yet) on a background
    thread from now on: for work that the caller's next steps need and that can overlap
    them (numpy and shapely release the GIL, llvmlite too)."""
    load_later(names)
    _start()


def _start() -> None:
    """Start a thread on the names asked for (after the running one, if any)."""
    global _thread
    if not _requested:
        return
    names = list(_requested)
    _requested.clear()
    _loaded.update(names)
    previous = _thread

    def run() -> None:
        if previous is not None:
            previous.join()
        _load(names)

    _thread = threading.Thread(target=run, name="mctp-kernel-loading", daemon=True)
    _thread.start()


@contextmanager
def while_workers_run():
    """Context of a phase in which this process waits for its workers: the kernels asked
    for with :func:`load_later` load on a background thread meanwhile (the thread is
    not waited for here; the next fork, or the kernels' first call, waits as needed)."""
    _start()
    yield


def wait_for_loading() -> float:
    """Wait until the background loading (if any) has finished; the seconds waited."""
    global _thread
    thread = _thread
    if thread is None:
        return 0.0
    start = time.perf_counter()
    thread.join()
    _thread = None
    return time.perf_counter() - start


atexit.register(wait_for_loading)  # never leave numba mid-load at interpreter exit
