"""Background loading of cached numba kernels (mctp.support.kernel_loading)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

from mctp.pipeline.bilevel import solve_modules
from mctp.pipeline.kernels import LOOP_KERNELS
from mctp.solvers.registry import UPPER_BACKENDS

GA_KERNELS = UPPER_BACKENDS["deap"].kernels

ROOT = Path(__file__).resolve().parents[2]
KERNEL = "mctp.geometry.routes.route_refine:walk_back"


def _fresh(code: str) -> dict:
    """Run ``code`` in a fresh interpreter (numba's state is per process); its last
    stdout line as JSON."""
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    out = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=env, cwd=ROOT,
                         capture_output=True, text=True, timeout=300, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_solve_modules_name_what_a_solve_runs():
    ga = solve_modules("deap", "highs")
    assert ga[:1] == ["deap"] and "highspy" in ga and "mctp.solvers.upper.deap_ga" in ga
    assert GA_KERNELS and set(GA_KERNELS + LOOP_KERNELS) <= set(ga)
    assert set(GA_KERNELS) <= set(solve_modules("deap", "none"))
    assert not set(LOOP_KERNELS) & set(solve_modules("deap", "none"))
    assert not any(":" in name for name in solve_modules("ortools", "highs"))


def test_cached_kernel_loads_on_the_worker_phase_without_compiling():
    # a first process makes sure the cache holds the kernel (it compiles it if not) ...
    _fresh("""
        import json, numpy as np
        from mctp.geometry.routes.route_refine import walk_back
        walk_back(np.array([0, 0, 1], dtype=np.int32), 0, 2)  # as a route table's row
        print(json.dumps({}))
    """)
    # ... a second one loads it in the background, before anything calls it
    found = _fresh(f"""
        import json
        from mctp.support.kernel_loading import load_later, wait_for_loading, while_workers_run
        from mctp.support.process_pool import fork_pool_allowed
        from mctp.geometry.routes import route_refine
        kernel = route_refine.walk_back
        before = len(kernel.overloads)
        load_later(["{KERNEL}", "no.such.module:kernel",
                    "mctp.geometry.routes.route_refine:nothing"])
        with while_workers_run():
            pass
        fork_pool_allowed()  # waits for the loading thread
        import mctp.support.kernel_loading as loading
        print(json.dumps({{"before": before, "after": len(kernel.overloads),
                          "misses": sum(kernel.stats.cache_misses.values()),
                          "hits": sum(kernel.stats.cache_hits.values()),
                          "running": loading._thread is not None,
                          "again": wait_for_loading()}}))
    """)
    assert found["before"] == 0 and found["after"] >= 1
    assert found["hits"] >= 1 and found["misses"] == 0  # loaded, nothing compiled
    assert not found["running"] and found["again"] == 0.0


def test_nothing_loads_without_a_worker_phase():
    found = _fresh(f"""
        import json
        from mctp.support.kernel_loading import load_later, wait_for_loading
        from mctp.geometry.routes import route_refine
        load_later(["{KERNEL}"])
        wait_for_loading()
        print(json.dumps({{"after": len(route_refine.walk_back.overloads)}}))
    """)
    assert found["after"] == 0


def test_every_named_kernel_is_a_cached_numba_kernel():
    import importlib

    from mctp.geometry.legs.kernels import LEG_KERNELS

    for name in LEG_KERNELS + GA_KERNELS + LOOP_KERNELS:
        module, _, kernel = name.partition(":")
        found = getattr(importlib.import_module(module), kernel)
        assert found._cache._cache_file is not None, name  # njit(cache=True)
