"""The registry of backends: lookup by name, availability with the reason, lazy imports.

Adding a backend means one module with a ``solve`` function and one line here.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from mctp.errors import InputError, closest_hint


@dataclass(frozen=True)
class Availability:
    """Whether a backend can run here; truthy only when it can, with the reason if not."""

    ok: bool
    reason: str = ""

    def __bool__(self) -> bool:
        return self.ok


@dataclass(frozen=True)
class Backend:
    """A solver backend: where its ``solve`` lives and what it needs."""

    name: str
    level: str
    module: str
    description: str
    requires: tuple[str, ...] = ()
    install: str = ""
    function: str = "solve"

    def available(self) -> Availability:
        """Check that the libraries it needs import (without running anything)."""
        for lib in self.requires:
            try:
                importlib.import_module(lib)
            except ImportError as exc:
                hint = f"; install it with: {self.install}" if self.install else ""
                return Availability(False, f"{lib} cannot be imported ({exc}){hint}")
        return Availability(True)

    def load(self):
        """The backend's ``solve`` function; raises InputError naming the fix if missing."""
        status = self.available()
        if not status:
            raise InputError(f"{self.level} solver '{self.name}' is unavailable: {status.reason}")
        return getattr(importlib.import_module(self.module), self.function)


UPPER_BACKENDS: dict[str, Backend] = {
    b.name: b for b in (
        Backend("deap", "upper", "mctp.solvers.upper.deap_ga",
                "the paper's GA (DEAP): two-layer chromosome, recharge-inserting decoder",
                ("deap", "numba"), "pip install deap numba"),
        Backend("ortools", "upper", "mctp.solvers.upper.ortools_routing",
                "OR-Tools routing with guided local search", ("ortools",),
                "pip install ortools"),
        Backend("milp", "upper", "mctp.solvers.upper.milp",
                "exact Pyomo MILP solved by HiGHS (small instances)", ("pyomo", "highspy"),
                "pip install pyomo highspy"),
    )
}

LOWER_BACKENDS: dict[str, Backend] = {
    b.name: b for b in (
        Backend("highs", "lower", "mctp.solvers.lower.pyomo_milp",
                "holding-time MILP solved by HiGHS (highspy)", ("highspy",),
                "pip install pyomo highspy", "solve_highs"),
        Backend("cbc", "lower", "mctp.solvers.lower.pyomo_milp",
                "holding-time MILP (Pyomo) solved by CBC (PATH or PuLP's executable)",
                ("pyomo", "pulp"), "pip install pyomo pulp", "solve_cbc"),
        Backend("cpsat", "lower", "mctp.solvers.lower.cpsat",
                "holding-time assignment on OR-Tools CP-SAT (1 ms time units)", ("ortools",),
                "pip install ortools"),
        Backend("auto", "lower", "mctp.solvers.lower.auto",
                "per part: HiGHS when sparse, CP-SAT when dense (>= 150 disjunctions)",
                ("highspy", "ortools"), "pip install highspy ortools"),
        Backend("greedy", "lower", "mctp.solvers.lower.greedy",
                "priority planning (first come, first served): a fast baseline, no bound"),
    )
}


def _get(table: dict[str, Backend], level: str, name: str) -> Backend:
    if name not in table:
        raise InputError(f"unknown {level} solver '{name}'; choose from: "
                         f"{', '.join(sorted(table))}" + closest_hint(name, table))
    return table[name]


def get_upper(name: str) -> Backend:
    """The upper-level backend called ``name``."""
    return _get(UPPER_BACKENDS, "upper", name)


def get_lower(name: str) -> Backend:
    """The lower-level backend called ``name``."""
    return _get(LOWER_BACKENDS, "lower", name)


def all_backends() -> list[Backend]:
    """Every registered backend, upper first."""
    return list(UPPER_BACKENDS.values()) + list(LOWER_BACKENDS.values())


def check_params(solver: str, params: dict | None, known) -> dict:
    """A copy of ``params``; an unknown key raises InputError naming the closest known one."""
    params = dict(params or {})
    for key in params:
        if key not in known:
            raise InputError(f"{solver}: unknown parameter '{key}'" + closest_hint(key, known)
                             + f"; known: {', '.join(known)}")
    return params
