"""Stop criteria shared by all backends: small callables, combinable with ``|``.

The registry passes every backend a criterion (:func:`time_limit`): a backend with its
own loop (the GA) calls it once per iteration and stops when it says so; a backend that
hands the limit to a library (MILP, CP-SAT, OR-Tools) reads its :attr:`time_limit_s`.
A criterion that fired names the termination reason of the result in :attr:`reason`
(``time_limit``, ``iteration_limit``, ``converged``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field


class StoppingCriterion:
    """Called once per iteration with the best objective so far; true means stop."""

    #: The termination reason when this criterion stops a run.
    reason = "unknown"

    def start(self) -> None:
        """Reset before a run."""

    def __call__(self, best: float) -> bool:  # pragma: no cover - interface
        raise NotImplementedError

    def __or__(self, other: StoppingCriterion) -> StoppingCriterion:
        return AnyOf((self, other))

    @property
    def time_limit_s(self) -> float | None:
        """The wall-clock limit this criterion enforces, if any."""
        return None


@dataclass
class MaxRuntime(StoppingCriterion):
    """Stop after ``seconds`` of wall time."""

    reason = "time_limit"
    seconds: float
    _t0: float = field(default=0.0, repr=False)

    def start(self) -> None:
        self._t0 = time.perf_counter()

    def __call__(self, best: float) -> bool:
        return time.perf_counter() - self._t0 >= self.seconds

    @property
    def time_limit_s(self) -> float | None:
        return self.seconds


@dataclass
class MaxIterations(StoppingCriterion):
    """Stop after ``iterations`` calls (generations, for the GA)."""

    reason = "iteration_limit"
    iterations: int
    _count: int = field(default=0, repr=False)

    def start(self) -> None:
        self._count = 0

    def __call__(self, best: float) -> bool:
        self._count += 1
        return self._count > self.iterations


@dataclass
class NoImprovement(StoppingCriterion):
    """Stop after ``iterations`` calls without the best improving."""

    reason = "converged"
    iterations: int
    _best: float = field(default=float("inf"), repr=False)
    _stale: int = field(default=0, repr=False)

    def start(self) -> None:
        self._best, self._stale = float("inf"), 0

    def __call__(self, best: float) -> bool:
        if best < self._best - 1e-12:
            self._best, self._stale = best, 0
        else:
            self._stale += 1
        return self._stale >= self.iterations


@dataclass
class AnyOf(StoppingCriterion):
    """Stop when any of ``criteria`` says so."""

    criteria: tuple[StoppingCriterion, ...]
    reason: str = field(default="unknown", repr=False)

    def start(self) -> None:
        self.reason = "unknown"
        for c in self.criteria:
            c.start()

    def __call__(self, best: float) -> bool:
        fired = [c for c in self.criteria if c(best)]  # every criterion sees every call
        if fired:
            self.reason = fired[0].reason
        return bool(fired)

    @property
    def time_limit_s(self) -> float | None:
        limits = [c.time_limit_s for c in self.criteria if c.time_limit_s is not None]
        return min(limits) if limits else None


@dataclass
class NoLimit(StoppingCriterion):
    """Never stops: the backend runs to its own end (the GA's generations, an optimum)."""

    def __call__(self, best: float) -> bool:
        return False


def time_limit(seconds: float | None) -> StoppingCriterion:
    """The stop criterion of a wall-clock limit: :class:`MaxRuntime`, or :class:`NoLimit`."""
    return NoLimit() if seconds is None else MaxRuntime(float(seconds))
