"""The first-run notice finds numba kernels that have not been compiled and cached yet."""

from __future__ import annotations

import importlib
import sys

from mctp.support.compile_notice import uncompiled_kernels


def test_uncompiled_kernel_is_found_until_it_runs(tmp_path, monkeypatch):
    """A fresh cached kernel has no index; after its first call it has one."""
    (tmp_path / "fresh_kernels.py").write_text(
        "from numba import njit\n\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    module = importlib.import_module("fresh_kernels")
    try:
        assert uncompiled_kernels(["fresh_kernels"]) == ["fresh_kernels.twice"]
        assert module.twice(3) == 6
        assert uncompiled_kernels(["fresh_kernels"]) == []
    finally:
        sys.modules.pop("fresh_kernels", None)
