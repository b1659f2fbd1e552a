"""Results that every backend returns: the answer, why it stopped, and statistics."""

from __future__ import annotations

from dataclasses import dataclass, field

from mctp.models.upper import AllocationPlan, Evaluation

#: Statuses: ``optimal`` (proven), ``feasible``, ``infeasible`` (proven), ``timeout``
#: (stopped by the time limit, with the best plan found), ``error``.
STATUSES = ("optimal", "feasible", "infeasible", "timeout", "error")


@dataclass(frozen=True)
class UpperResult:
    """What an upper-level backend returns, re-scored by :func:`mctp.models.upper.evaluate`.

    ``history`` is the convergence: ``(seconds, iteration, best F)`` rows.
    """

    solver: str
    plan: AllocationPlan | None
    evaluation: Evaluation | None
    status: str
    runtime_s: float
    iterations: int
    bound: float | None = None
    history: tuple[tuple[float, int, float], ...] = field(default=(), repr=False)
    message: str = ""

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"unknown status '{self.status}'")

    @property
    def objective(self) -> float:
        """F of the plan (inf without one)."""
        return self.evaluation.F if self.evaluation is not None else float("inf")

    @property
    def gap(self) -> float | None:
        """Relative gap to the bound, where a bound is known."""
        if self.bound is None or self.evaluation is None:
            return None
        return max(0.0, (self.objective - self.bound) / max(abs(self.objective), 1e-12))

    def summary(self) -> dict:
        """A flat dict for tables and records."""
        out = {"solver": self.solver, "status": self.status, "runtime_s": round(self.runtime_s, 3),
               "iterations": self.iterations, "bound": self.bound, "gap": self.gap}
        if self.evaluation is not None:
            out.update(self.evaluation.as_dict())
            out["feasible"] = self.evaluation.feasible
        return out


@dataclass(frozen=True)
class LowerResult:
    """What a lower-level backend returns: the holds and why it stopped.

    ``holds_s`` is ``None`` when no feasible assignment was found; ``objective`` is the
    total hold (f4) re-scored by :func:`mctp.models.lower.check_holds`'s problem.
    """

    solver: str
    holds_s: tuple[float, ...] | None
    status: str
    runtime_s: float
    objective: float | None = None
    bound: float | None = None
    message: str = ""

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"unknown status '{self.status}'")

    @property
    def gap(self) -> float | None:
        """Relative gap between the objective and the bound, where both are known."""
        if self.objective is None or self.bound is None:
            return None
        return max(0.0, (self.objective - self.bound) / max(abs(self.objective), 1e-9))
