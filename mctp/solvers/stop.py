"""Stop criteria shared by all backends: small callables, combinable with ``|``.

The registry passes every backend a criterion (:func:`time_limit`): a backend with its
own loop (the GA) calls it once per iteration and stops when it says so; a backend that
hands the limit to a library (MILP, CP-SAT, OR-Tools) reads its :attr:`time_limit_s`,
and a lower backend also its :attr:`work_limit` (:class:`WorkLimit`: a budget of the
solver's own deterministic work, so that the answer does not depend on the machine's
load).
A criterion that fired names the termination reason of the result in :attr:`reason`
(``time_limit``, ``iteration_limit``, ``converged``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from mctp.errors import InputError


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

    @property
    def work_limit(self) -> WorkLimit | None:
        """The deterministic work limit this criterion carries, if any."""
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

    @property
    def work_limit(self) -> WorkLimit | None:
        limits = [c.work_limit for c in self.criteria if c.work_limit is not None]
        return limits[0] if limits else None


@dataclass(frozen=True)
class WorkLimit(StoppingCriterion):
    """A lower backend's budget of its own deterministic work, per model it solves.

    ``nodes``: branch-and-bound nodes of one MILP (HiGHS ``mip_max_nodes``, CBC
    ``maxNodes``); ``deterministic_s``: CP-SAT's deterministic time of one model
    (``max_deterministic_time``, its work measure in "seconds" that do not depend on the
    load). Priority planning needs none (it is deterministic). A lower solve given one
    (:func:`mctp.solvers.lower.by_parts.solve_by_parts`) answers the same on a busy
    machine as on an idle one as long as its wall-clock limit is not reached; the bilevel
    loop uses one (:data:`mctp.pipeline.oracle.LOOP_WORK_LIMIT`). As an iteration criterion it
    never fires; a solve stopped by it ends as ``iteration_limit``.
    """

    nodes: int
    deterministic_s: float
    reason = "iteration_limit"

    def __post_init__(self) -> None:
        if not (isinstance(self.nodes, int) and self.nodes >= 1 and self.deterministic_s > 0):
            raise InputError(f"a work limit needs nodes >= 1 and deterministic_s > 0, got "
                             f"{self.nodes!r} and {self.deterministic_s!r}")

    def __call__(self, best: float) -> bool:
        return False

    @property
    def work_limit(self) -> WorkLimit | None:
        return self


@dataclass
class NoLimit(StoppingCriterion):
    """Never stops: the backend runs to its own end (the GA's generations, an optimum)."""

    def __call__(self, best: float) -> bool:
        return False


def time_limit(seconds: float | None) -> StoppingCriterion:
    """The stop criterion of a wall-clock limit: :class:`MaxRuntime`, or :class:`NoLimit`."""
    return NoLimit() if seconds is None else MaxRuntime(float(seconds))
