"""The one result type of every backend, upper and lower: the answer, why it stopped, statistics.

Shaped like Pyomo's ``contrib.solver`` results: *why the solver stopped*
(:data:`TERMINATIONS`) is kept apart from *what the answer is* (:data:`SOLUTIONS`):

termination
    ``optimal`` (proven), ``time_limit``, ``iteration_limit`` (generations, solutions,
    nodes), ``converged`` (a heuristic's own end: no improvement, a local optimum, every
    drone planned), ``infeasible`` (proven: no answer exists), ``error`` (the solver
    failed, or its answer broke the model), ``unknown``.
solution_status
    ``optimal``, ``feasible``, ``infeasible`` (an answer that breaks a constraint, as the
    level's evaluator finds), ``none``.

Upper level: ``solution`` is the :class:`~mctp.models.upper.AllocationPlan` and
``evaluation`` its :func:`~mctp.models.upper.evaluate` verdict (``objective`` is its F).
Lower level: ``solution`` is the tuple of holds (s) of the
:class:`~mctp.models.lower.HoldingProblem` and ``objective`` their total (f4, plus the
makespan tie-break), re-scored by the problem. ``status`` is the one-word summary the
plan files and run records have always carried (``optimal``, ``feasible``, ``timeout``,
``infeasible``, ``error``), derived from the two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

#: Why a solver stopped.
TERMINATIONS = ("optimal", "time_limit", "iteration_limit", "converged", "infeasible",
                "error", "unknown")
#: What its answer is.
SOLUTIONS = ("optimal", "feasible", "infeasible", "none")
#: The one-word summaries of :attr:`Result.status`.
STATUSES = ("optimal", "feasible", "infeasible", "timeout", "error")
#: Denominator floor of the relative gap.
GAP_FLOOR = 1e-9


@dataclass(frozen=True)
class Result:
    """What a backend returns; see the module docstring.

    Parameters
    ----------
    solver
        The backend's registry name.
    level
        ``upper`` or ``lower``.
    termination, solution_status
        See :data:`TERMINATIONS` and :data:`SOLUTIONS`.
    solution
        The answer (an allocation or the holds), ``None`` without one.
    objective
        Its objective re-scored by the level's evaluator (``None`` without one).
    bound
        A proven lower bound on the objective, where the backend has one.
    runtime_s, iterations
        Wall-clock seconds of the call; the backend's iterations (generations, solutions,
        nodes).
    history
        Convergence: ``(seconds, iteration, best objective)`` rows.
    message
        What the backend said (one line).
    extras
        Backend-specific figures (JSON-able).
    evaluation
        Upper level: the evaluator's verdict on ``solution``.
    """

    solver: str
    level: str
    termination: str
    solution_status: str
    solution: Any = None
    objective: float | None = None
    bound: float | None = None
    runtime_s: float = 0.0
    iterations: int = 0
    history: tuple[tuple[float, int, float], ...] = field(default=(), repr=False)
    message: str = ""
    extras: dict = field(default_factory=dict)
    evaluation: Any = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if self.level not in ("upper", "lower"):
            raise ValueError(f"level must be upper or lower, got '{self.level}'")
        if self.termination not in TERMINATIONS:
            raise ValueError(f"unknown termination '{self.termination}'")
        if self.solution_status not in SOLUTIONS:
            raise ValueError(f"unknown solution status '{self.solution_status}'")
        if (self.solution is None) != (self.solution_status == "none"):
            raise ValueError("solution_status 'none' goes with no solution, and only then")

    # ---------------------------------------------------------------- the summary

    @property
    def status(self) -> str:
        """One word: ``error``, ``infeasible``, ``timeout``, ``optimal`` or ``feasible``."""
        if self.termination == "error":
            return "error"
        if self.termination == "infeasible" or self.solution_status == "infeasible":
            return "infeasible"
        if self.termination == "time_limit":
            return "timeout"
        return "optimal" if self.solution_status == "optimal" else "feasible"

    @property
    def has_solution(self) -> bool:
        """Whether there is an answer (feasible or not)."""
        return self.solution is not None

    def is_feasible(self) -> bool:
        """Whether the answer is feasible (optimal or feasible)."""
        return self.solution_status in ("optimal", "feasible")

    @property
    def gap(self) -> float | None:
        """Relative gap ``(objective - bound) / |objective|``, where both are known."""
        if self.objective is None or self.bound is None or not math.isfinite(self.objective):
            return None
        return max(0.0, (self.objective - self.bound) / max(abs(self.objective), GAP_FLOOR))

    # ---------------------------------------------------------------- level views

    @property
    def plan(self):
        """Upper level: the allocation (``None`` without one)."""
        return self.solution if self.level == "upper" else None

    @property
    def holds_s(self) -> tuple[float, ...] | None:
        """Lower level: the holds in seconds (``None`` without them)."""
        return self.solution if self.level == "lower" else None

    def to_record(self, history_rows: int | None = None) -> dict:
        """The result as a JSON-able record (``Schedule.stats["upper"]`` / ``["lower"]``).

        ``history_rows``: keep only the last that many rows of the history.
        """
        history = self.history if history_rows is None else self.history[-history_rows:]
        return {"solver": self.solver, "status": self.status, "termination": self.termination,
                "solution_status": self.solution_status, "objective": self.objective,
                "bound": self.bound, "gap": self.gap, "runtime_s": round(self.runtime_s, 3),
                "iterations": self.iterations, "message": self.message,
                "extras": dict(self.extras), "history": [list(h) for h in history]}


def solution_status_of(feasible: bool, proven: bool) -> str:
    """``optimal`` when ``proven`` and ``feasible``, else ``feasible`` or ``infeasible``."""
    if not feasible:
        return "infeasible"
    return "optimal" if proven else "feasible"


def upper_result(solver: str, plan, evaluation, termination: str, runtime_s: float,
                 iterations: int = 0, bound: float | None = None, history=(),
                 message: str = "", extras: dict | None = None) -> Result:
    """An upper-level :class:`Result`: the solution status from the evaluator's verdict.

    Its parameters are the :class:`Result` fields it fills, most of them optional.
    """
    if plan is None:
        status = "none"
    else:
        status = solution_status_of(evaluation.feasible, termination == "optimal")
    return Result(solver, "upper", termination, status, plan,
                  None if evaluation is None else evaluation.F, bound, runtime_s, iterations,
                  tuple(history), message, dict(extras or {}), evaluation)


def lower_result(solver: str, holds, termination: str, runtime_s: float,
                 objective: float | None = None, bound: float | None = None,
                 message: str = "", feasible: bool = True, extras: dict | None = None,
                 iterations: int = 0) -> Result:
    """A lower-level :class:`Result`; ``feasible``: whether the holds pass the checker.

    Its parameters are the :class:`Result` fields it fills, most of them optional.
    """
    if holds is None:
        status = "none"
    else:
        holds = tuple(holds)
        status = solution_status_of(feasible, termination == "optimal")
    return Result(solver, "lower", termination, status, holds, objective, bound, runtime_s,
                  iterations, (), message, dict(extras or {}))
