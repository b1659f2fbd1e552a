"""The GA's kernel warm-up (mctp.pipeline.warmup)."""

from __future__ import annotations

import pytest

from mctp.pipeline.warmup import (
    LOOP_ENTRY_KERNELS,
    LOOP_KERNEL_MODULES,
    UPPER_ENTRY_KERNELS,
    UPPER_KERNEL_MODULES,
    compile_upper_kernels,
    wait_for_warm_up,
    warm_upper_kernels,
)
from mctp.support.compile_notice import uncompiled_kernels


def test_tiny_problem_runs_every_entry_kernel(monkeypatch):
    """After the warm-up's own GA run and conflicts, every entry kernel of the GA and of
    the hold loop has a cache index, so a warm-up is not started again (and none for
    another backend or when switched off)."""
    monkeypatch.setenv("MCTP_WARMUP", "1")
    compile_upper_kernels()
    missing = {name.rsplit(".", 1)[1]
               for name in uncompiled_kernels(UPPER_KERNEL_MODULES + LOOP_KERNEL_MODULES)}
    assert not missing & set(UPPER_ENTRY_KERNELS + LOOP_ENTRY_KERNELS)
    assert warm_upper_kernels("deap") is None
    assert warm_upper_kernels("ortools") is None


def test_warm_up_process_finishes(monkeypatch):
    """With the kernels reported missing, the forked warm-up runs the GA and exits 0."""
    import mctp.support.compile_notice as notice

    monkeypatch.setenv("MCTP_WARMUP", "1")
    monkeypatch.setattr(notice, "uncompiled_kernels",
                        lambda modules: [f"{UPPER_KERNEL_MODULES[0]}.decode_rows"])
    process = warm_upper_kernels("deap")
    if process is None:
        pytest.skip("no fork start method here")
    assert wait_for_warm_up() >= 0.0  # what a time-limited solve calls first
    assert process.exitcode == 0
    assert wait_for_warm_up() == 0.0  # nothing left to wait for

