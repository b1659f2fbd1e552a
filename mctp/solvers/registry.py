"""The registry of backends: lookup by name, availability with the reason, lazy imports.

Adding a backend means one module (a config dataclass and a function following
:mod:`mctp.solvers.contract`) and one :class:`Backend` entry here; ``mctp solvers``, the
``--upper``/``--lower`` choices and help of the command line, experiment configs and the
backend test matrix all read this table.

Time limits: ``time_limit_s=None`` means the backend's ``default_time_limit_s`` below,
for every backend (the one place these defaults live; ``mctp solvers`` prints them):

=========  ============================================================
deap       none: it stops after its ``generations`` (or ``stall_generations``)
ortools    10 s (the guided local search has no end of its own)
milp       60 s (arcs, model building and translation included)
lower      60 s for each of highs, cbc, cpsat and greedy
=========  ============================================================
"""

from __future__ import annotations

import dataclasses
import importlib
from dataclasses import dataclass

from mctp.errors import InputError, closest_hint
from mctp.solvers.contract import config_fields, parse_config
from mctp.solvers.lower.by_parts import solve_by_parts
from mctp.solvers.results import Result
from mctp.solvers.stop import WorkLimit, time_limit


@dataclass(frozen=True)
class Availability:
    """Whether a backend can run here; truthy only when it can, with the reason if not."""

    ok: bool
    reason: str = ""

    def __bool__(self) -> bool:
        return self.ok


@dataclass(frozen=True)
class Backend:
    """A solver backend: where its function and config live, and what it needs.

    Parameters
    ----------
    name, level, description
        Registry name, ``upper`` or ``lower``, one line for ``mctp solvers``.
    module, function, config
        The module (imported on use), its contract function (upper: ``solve``; lower:
        the one-model ``solve_one``) and its config dataclass.
    requires, install
        Libraries that must import, and how to install them.
    default_time_limit_s
        What ``time_limit_s=None`` means for it (see the module docstring).
    holds_in_search
        Upper level: whether its search takes the lower level (a ``hold_oracle``) into
        its fitness (the paper's bilevel loop); the others search on hold-free F.
    kernels
        Its cached numba kernels that a solve calls from Python, ``"module:function"``
        (loaded ahead of the search, :mod:`mctp.support.kernel_loading`).
    exact
        Lower level: whether ``function`` proves optima (then the parts are found by row
        generation; else by independent parts only).
    """

    name: str
    level: str
    module: str
    description: str
    requires: tuple[str, ...] = ()
    install: str = ""
    function: str = "solve"
    config: str = "Config"
    default_time_limit_s: float | None = 60.0
    holds_in_search: bool = False
    exact: bool = True
    kernels: tuple[str, ...] = ()

    def available(self) -> Availability:
        """Check that the libraries it needs import (without running anything)."""
        for lib in self.requires:
            try:
                importlib.import_module(lib)
            except ImportError as exc:
                hint = f"; install it with: {self.install}" if self.install else ""
                return Availability(False, f"{lib} cannot be imported ({exc}){hint}")
        return Availability(True)

    def _module(self):
        status = self.available()
        if not status:
            raise InputError(f"{self.level} solver '{self.name}' is unavailable: {status.reason}")
        return importlib.import_module(self.module)

    def entry(self):
        """The module's contract function; raises InputError naming the fix if missing."""
        return getattr(self._module(), self.function)

    def config_class(self) -> type:
        """The backend's config dataclass."""
        return getattr(self._module(), self.config)

    def parameters(self) -> dict:
        """``name -> default`` of its parameters (needs its module)."""
        return {k: default for k, (_, default) in config_fields(self.config_class()).items()}

    def make_config(self, params: dict | None = None):
        """``params`` read into the backend's config (checked; see
        :func:`~mctp.solvers.contract.parse_config`)."""
        return parse_config(self.config_class(), params, self.name)

    def solve(self, problem, *, seed: int = 0, time_limit_s: float | None = None,
              params: dict | None = None, progress: bool = False,
              work_limit: WorkLimit | None = None, **extra) -> Result:
        """Run the backend on ``problem`` (an AllocationProblem or a HoldingProblem).

        ``time_limit_s=None`` is :attr:`default_time_limit_s`; ``params`` become its
        config; ``extra`` (the ``hold_oracle``) goes to upper backends that take it. A
        lower backend is solved by parts (:func:`solve_by_parts`), under ``work_limit``
        (a :class:`~mctp.solvers.stop.WorkLimit`) if given; upper backends have none.
        """
        function, config = self.entry(), self.make_config(params)
        limit = self.default_time_limit_s if time_limit_s is None else float(time_limit_s)
        if self.level == "upper":
            return function(problem, config, seed=seed, stop=time_limit(limit),
                            progress=progress, **extra)
        result = solve_by_parts(problem, function, self.name, config, seed=seed,
                                time_limit_s=limit, exact=self.exact,
                                work_limit=work_limit)
        return result if result.solver == self.name else dataclasses.replace(
            result, solver=self.name)

    def load(self):
        """:meth:`solve`, once the backend is known to be available (raises InputError
        naming the fix if not)."""
        self._module()
        return self.solve


UPPER_BACKENDS: dict[str, Backend] = {
    b.name: b for b in (
        Backend("deap", "upper", "mctp.solvers.upper.deap_ga",
                "the paper's GA (DEAP): two-layer chromosome, recharge-inserting decoder",
                ("deap", "numba"), "pip install deap numba", config="DeapConfig",
                default_time_limit_s=None, holds_in_search=True,
                kernels=("mctp.solvers.upper.decoder:decode_rows",
                         "mctp.solvers.upper.route_crossover:route_exchange",
                         "mctp.solvers.upper.local_search:improve_chromosome")),
        Backend("ortools", "upper", "mctp.solvers.upper.ortools_routing",
                "OR-Tools routing with guided local search", ("ortools",),
                "pip install ortools", config="OrtoolsConfig", default_time_limit_s=10.0),
        Backend("milp", "upper", "mctp.solvers.upper.milp",
                "exact Pyomo MILP solved by HiGHS (small instances)", ("pyomo", "highspy"),
                "pip install pyomo highspy", config="MilpUpperConfig",
                default_time_limit_s=60.0),
    )
}

LOWER_BACKENDS: dict[str, Backend] = {
    b.name: b for b in (
        Backend("highs", "lower", "mctp.solvers.lower.pyomo_milp",
                "holding-time MILP solved by HiGHS (highspy, on the model's arrays)",
                ("highspy",), "pip install highspy", "solve_highs", "MilpConfig"),
        Backend("cbc", "lower", "mctp.solvers.lower.pyomo_milp",
                "holding-time MILP (Pyomo) solved by CBC (PATH or PuLP's executable)",
                ("pyomo", "pulp"), "pip install pyomo pulp", "solve_cbc", "MilpConfig"),
        Backend("cpsat", "lower", "mctp.solvers.lower.cpsat",
                "holding-time assignment on OR-Tools CP-SAT (1 ms time units)", ("ortools",),
                "pip install ortools", "solve_one", "CpsatConfig"),
        Backend("auto", "lower", "mctp.solvers.lower.auto",
                "per part: HiGHS when sparse, CP-SAT when dense (>= 150 disjunctions)",
                ("highspy", "ortools"), "pip install highspy ortools", "solve_one",
                "AutoConfig"),
        Backend("greedy", "lower", "mctp.solvers.lower.greedy",
                "priority planning (first come, first served): a fast baseline, no bound",
                function="solve_one", config="GreedyConfig", exact=False),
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


def backend_names(level: str, with_none: bool = False) -> list[str]:
    """The registered names of ``level`` (``upper`` / ``lower``), plus ``none`` if asked."""
    table = UPPER_BACKENDS if level == "upper" else LOWER_BACKENDS
    return list(table) + (["none"] if with_none else [])
