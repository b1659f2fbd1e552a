"""Stop criteria: each one and their combination."""

from __future__ import annotations

import time

from mctp.solvers.stop import MaxIterations, MaxRuntime, NoImprovement


def test_max_iterations_and_no_improvement_combine():
    """`|` stops at whichever criterion fires first."""
    stop = MaxIterations(10) | NoImprovement(3)
    stop.start()
    calls = [stop(v) for v in (5.0, 4.0, 4.0, 4.0, 4.0)]
    assert calls == [False, False, False, False, True]
    stop.start()
    assert not any(stop(10.0 - k) for k in range(10)) and stop(0.0)


def test_max_runtime_reports_its_limit():
    """A runtime limit fires after its seconds and is visible through a combination."""
    stop = MaxRuntime(0.05) | MaxIterations(10**9)
    assert stop.time_limit_s == 0.05
    stop.start()
    assert not stop(1.0)
    time.sleep(0.06)
    assert stop(1.0)
