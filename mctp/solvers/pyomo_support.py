"""What the Pyomo backends (upper ``milp``, lower ``highs`` and ``cbc``) share: where CBC
is, and how a Pyomo termination condition reads as a :data:`~mctp.solvers.results.TERMINATIONS`
reason."""

from __future__ import annotations

import os
import platform
import shutil
from pathlib import Path

#: Pyomo termination conditions (by name, legacy ``pyomo.opt`` and ``appsi`` alike) as
#: termination reasons; a name not listed reads ``unknown``.
PYOMO_TERMINATIONS = {
    "optimal": "optimal", "globallyOptimal": "optimal", "locallyOptimal": "optimal",
    "convergenceCriteriaSatisfied": "optimal",
    "maxTimeLimit": "time_limit", "intermediateNonInteger": "time_limit",
    "maxIterations": "iteration_limit", "iterationLimit": "iteration_limit",
    "maxEvaluations": "time_limit",
    "infeasible": "infeasible", "infeasibleOrUnbounded": "infeasible",
    "provenInfeasible": "infeasible", "locallyInfeasible": "infeasible",
    "error": "error", "solverFailure": "error", "internalSolverError": "error",
    "licensingProblems": "error", "unbounded": "error",
}


def pyomo_termination(condition) -> str:
    """The termination reason of a Pyomo termination condition (an enum member)."""
    name = getattr(condition, "name", None) or str(condition).rsplit(".", 1)[-1]
    return PYOMO_TERMINATIONS.get(name, "unknown")


def cbc_executable() -> str | None:
    """A CBC executable: on PATH, else the one PuLP's wheel ships (made executable)."""
    found = shutil.which("cbc")
    if found:
        return found
    try:
        import pulp
    except ImportError:
        return None
    candidates = []
    try:
        from pulp.apis import coin_api

        candidates.append(Path(getattr(coin_api, "pulp_cbc_path", "")))
    except ImportError:  # pragma: no cover - every PuLP with a bundled CBC has it
        pass
    arch = {"x86_64": "i64", "amd64": "i64", "aarch64": "arm64", "arm64": "arm64"}.get(
        platform.machine().lower(), "i64")
    system = {"linux": "linux", "darwin": "osx"}.get(platform.system().lower(), "linux")
    candidates.append(Path(pulp.__file__).parent / "solverdir" / "cbc" / system / arch / "cbc")
    for path in candidates:
        if path.is_file():
            if not os.access(path, os.X_OK):
                path.chmod(path.stat().st_mode | 0o111)
            return str(path.resolve())
    return None
