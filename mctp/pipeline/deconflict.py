"""The final lower solve: a plan's holds and its schedule, with the conflicts counted.

The plan's schedule is built without holds and its exact conflicts counted
(``before``); the lower level's holds (or the loop's, when they are better: see
:func:`final_holds`) make the schedule again and its conflicts are counted once more
(``after``). In grid mode (``rules.mode == "grid"``, the paper's reproduction mode) the
10 s state-time graph's counts stand beside the exact ones.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from mctp.errors import SolverError
from mctp.geometry.conflicts.offsets import conflict_report
from mctp.models.lower import HoldingProblem, check_holds
from mctp.models.upper import AllocationPlan, Evaluation, evaluate
from mctp.pipeline.levels import Lower
from mctp.pipeline.oracle import HoldOracle, final_holding
from mctp.pipeline.problems import Problems
from mctp.plans.schedule import Schedule, build_schedule, timelines
from mctp.plans.state_time import state_time_graph


@dataclass(frozen=True)
class LoopAnswer:
    """What the hold loop found for the plan that the search returned.

    Parameters
    ----------
    holds
        The loop's holds of the plan (the lower level's array), else ``None``.
    holding
        The loop's :class:`~mctp.models.lower.HoldingProblem` of the plan (the same data
        as a build here: the same legs, rules and settings), else ``None`` (also when
        the loop settled the plan at zero holds without it).
    """

    holds: np.ndarray | None = field(default=None, repr=False)
    holding: HoldingProblem | None = field(default=None, repr=False)

    @classmethod
    def of(cls, oracle: HoldOracle | None, plan: AllocationPlan) -> LoopAnswer:
        """The answer of ``oracle`` (``None``: no loop) for ``plan``."""
        if oracle is None:
            return cls()
        best = oracle.best_holding
        holding = best[1] if best is not None and best[0] == plan else None
        return cls(oracle.holds.get(plan), holding)


@dataclass(frozen=True)
class Deconflicted:
    """A plan deconflicted by the lower level.

    Parameters
    ----------
    schedule
        Its schedule (with the holds, if any).
    evaluation
        The evaluator's verdict with the holds counted.
    conflicts
        The conflict counts before and after the holds (:func:`conflict_counts`).
    stats
        ``lower`` (the final solve's record, when there is a lower level) and
        ``lower_s``.
    """

    schedule: Schedule
    evaluation: Evaluation
    conflicts: dict
    stats: dict


def deconflict(problems: Problems, plan: AllocationPlan, lower: Lower,
               limit_s: float | None, loop: LoopAnswer = LoopAnswer()) -> Deconflicted:
    """Deconflict the allocation ``plan`` with ``lower.run`` (``None``: not at all) within
    ``limit_s``. A plan whose holds are all zero keeps its hold-free schedule and
    conflict count.

    Raises
    ------
    SolverError
        When the lower level finds no conflict-free holds.
    """
    schedule = build_schedule(problems.problem, plan, problems.leg, problems.terminal_xyz)
    counts = conflict_counts(schedule, problems.rules, "before")
    holds: dict = {}
    stats: dict = {}
    t_lower = time.perf_counter()
    if lower.run is not None:
        holds, stats["lower"] = final_holds(problems, plan, lower, limit_s, loop)
        if holds:  # else the same schedule as without holds
            schedule = build_schedule(problems.problem, plan, problems.leg,
                                      problems.terminal_xyz, holds_s=holds)
    stats["lower_s"] = round(time.perf_counter() - t_lower, 3)
    evaluation = evaluate(problems.problem, plan, holds)
    if holds:
        counts.update(conflict_counts(schedule, problems.rules, "after"))
    else:  # the schedule checked "before"
        counts.update({key.replace("before", "after"): value for key, value in counts.items()})
    return Deconflicted(schedule, evaluation, counts, stats)


def final_holds(problems: Problems, plan: AllocationPlan, lower: Lower,
                limit_s: float | None, loop: LoopAnswer) -> tuple[dict, dict]:
    """The holds of ``plan`` (``{(route, position): seconds}``) by ``lower.run`` and its
    solve's record; the loop's holds are used instead when the final solve has none or
    more holding, and they pass :func:`~mctp.models.lower.check_holds` on the final
    holding problem (:func:`~mctp.pipeline.oracle.final_holding`, or the loop's own)."""
    holding = loop.holding if loop.holding is not None else final_holding(
        problems.problem, plan, problems.legs, problems.terminal_xyz, problems.rules)
    low = lower.run(holding, time_limit_s=limit_s)
    if _better_known(holding, low, loop.holds):
        low = dataclasses.replace(
            low, solution=tuple(loop.holds.tolist()), solution_status="feasible",
            objective=holding.objective(loop.holds),
            extras={**low.extras, "holds_from_loop": True},
            message=f"the loop's holds ({low.message or low.status})")
    record = low.to_record()
    record["extras"]["disjunctions"] = holding.n_disjunctions
    if holding.concurrent_only:
        record["extras"]["concurrent_only"] = True
    if low.holds_s is None:
        raise SolverError(f"lower solver '{lower.name}' found no conflict-free holds "
                          f"({low.status}: {low.message})")
    return holding.plan_holds(low.holds_s), record


def _better_known(holding, low, known) -> bool:
    """Whether the loop's ``known`` holds beat the final solve's answer ``low``: it has
    none or more holding, and they are valid on ``holding``."""
    if known is None or len(known) != holding.n_holds or not check_holds(holding, known)[0]:
        return False
    return low.holds_s is None or holding.objective(known) < low.objective - 1e-6


def conflict_counts(schedule: Schedule, rules, when: str) -> dict:
    """``{when: exact count}``, plus ``grid_<when>`` (the 10 s grid's count) in grid mode."""
    counts = {when: conflict_report(timelines(schedule), rules).count}
    if rules.mode == "grid":
        counts[f"grid_{when}"] = len(state_time_graph(schedule, rules.dt_s)
                                     .grid_conflicts(rules))
    return counts
