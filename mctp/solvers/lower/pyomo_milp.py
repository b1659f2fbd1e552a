"""The holding-time assignment as a MILP, solved by HiGHS (highspy) or CBC (Pyomo).

The formulation (:func:`holding_milp`, arrays shared by both solvers):

* columns: the holds (whole steps in grid mode), one binary ``z`` per disjunction that
  stays open (``z = 0``: its first side holds, ``z = 1``: its second), and the makespan
  when the problem weighs it;
* **event windows and per-disjunction big-M.** The incumbent's total hold ``U`` (see
  below) caps the total (every optimum is kept). Each side
  ``E[x] - E[y] <= c`` then ranges over ``[k - H(y), k + H(x)]`` (``k`` the constants'
  difference, ``H`` the most the holds that delay only ``x`` or only ``y`` can sum to:
  ``min(U, cap * count)``): a side that always holds drops its disjunction, a side that
  never can fixes the other one as a plain row, and each big-M is the side's own range
  above its bound;
* **ordering shared by disjunctions of the same events.** The forbidden intervals of one
  leg pair (or the windows of a leg against one hover) are sorted; when one row's second
  side implies the next one's and its first side is implied by it, ``z_a <= z_b`` (the
  binaries of one pair of events are monotone: the offset passes the intervals in order);
* **the incumbent** (row generation's best holds of the whole problem, else priority
  planning's) gives the cap ``U`` above, is HiGHS's objective cutoff (``objective_bound``
  just below ``U``: when HiGHS finds nothing better, the incumbent is the optimum) and
  the answer kept on a time-out. It is not passed as a MIP start: HiGHS 1.16 can declare
  such a start optimal on the presolved model with a wrong objective offset
  (:data:`MIP_START`);
* sortie rows (landing minus take-off within the endurance), the total-hold cap and, with
  a makespan weight, ``E[end] <= T``.

The registry solves it by parts and row generation
(:func:`~mctp.solvers.lower.by_parts.solve_by_parts`). HiGHS gets the arrays directly through
highspy (so that its time limit covers the solve, which the Pyomo interface does not
honour), CBC
through a Pyomo model built from the same arrays. Objective: the total hold (f4), plus
the problem's makespan weight times the latest end-station arrival.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from mctp.errors import InputError
from mctp.models.lower import HoldingProblem, check_holds
from mctp.solvers.lower import greedy
from mctp.solvers.pyomo_support import cbc_executable
from mctp.solvers.results import Result, lower_result
from mctp.solvers.stop import StoppingCriterion, WorkLimit, time_limit


@dataclass(frozen=True)
class MilpConfig:
    """The holding MILP's parameters: ``mip_gap``, the relative MIP gap (default 1e-6)."""

    mip_gap: float = 1e-6

    def __post_init__(self) -> None:
        if not 0.0 <= self.mip_gap < 1.0:
            raise InputError(f"parameter 'mip_gap' must be in [0, 1), got {self.mip_gap}")


def solve_highs(problem: HoldingProblem, config: MilpConfig | None = None, *, seed: int = 0,
                stop: StoppingCriterion | None = None, incumbent=None) -> Result:
    """One holding MILP of the whole of ``problem``, solved by HiGHS (see :func:`solve_one`)."""
    return solve_one(problem, config, solver="highs", seed=seed, stop=stop, incumbent=incumbent)


def solve_cbc(problem: HoldingProblem, config: MilpConfig | None = None, *, seed: int = 0,
              stop: StoppingCriterion | None = None, incumbent=None) -> Result:
    """One holding MILP of the whole of ``problem``, solved by CBC (see :func:`solve_one`)."""
    return solve_one(problem, config, solver="cbc", seed=seed, stop=stop, incumbent=incumbent)


#: Pass priority planning's holds to HiGHS as a MIP start (off: HiGHS 1.16 can declare a
#: MIP start optimal after presolve with a wrong objective offset; see the module notes).
#: Off, the known holds' total is HiGHS's objective cutoff instead (``objective_bound``),
#: which it honours correctly: the optima agree with and without the cutoff.
MIP_START = False
#: The cutoff lies this far (s), or the relative MIP gap if more, below the incumbent.
CUTOFF_ABS_S = 1e-6
#: Share of the time limit priority planning's first holds may take (no work limit).
GREEDY_SHARE = 0.2
#: HiGHS options under a work limit (the bilevel loop's solves): without the RINS and
#: RENS sub-MIPs, which take most of the time on the loop's parts and leave the optimum
#: the same. The incumbent is already HiGHS's cutoff, so they rarely find better.
WORK_LIMIT_HIGHS_OPTIONS = {"mip_heuristic_run_rins": False,
                            "mip_heuristic_run_rens": False}


@dataclass(frozen=True)
class HoldingMilp:
    """The holding MILP as arrays: minimise ``cost @ x`` with ``row_lo <= A x <= row_hi``.

    Parameters
    ----------
    cost, col_lo, col_hi, integer
        Per column: objective coefficient, bounds, whether integer.
    matrix
        ``A`` as a ``scipy.sparse.csr_matrix``.
    row_lo, row_hi
        Row bounds (``-inf`` / ``inf`` where open).
    n_holds, hold_scale
        The first ``n_holds`` columns are the holds, in seconds times ``1 / hold_scale``
        (``dt_s`` in grid mode, else 1).
    rows
        Per binary column after the holds, the disjunction it chooses a side of.
    forced
        Disjunctions whose one feasible side became a plain row: ``(k, side)``.
    infeasible
        A constant row (a sortie with no hold in it) is broken: no assignment exists.
    """

    cost: np.ndarray
    matrix: object
    row_lo: np.ndarray
    row_hi: np.ndarray
    col_lo: np.ndarray
    col_hi: np.ndarray
    integer: np.ndarray
    n_holds: int
    hold_scale: float
    rows: np.ndarray
    forced: tuple = ()
    infeasible: bool = False

    def start(self, problem: HoldingProblem, holds_s: np.ndarray) -> np.ndarray:
        """The column values of a feasible hold vector (a MIP start)."""
        holds_s = np.asarray(holds_s, dtype=float)
        e = problem.events(holds_s)
        x = np.zeros(len(self.cost))
        x[:self.n_holds] = holds_s / self.hold_scale
        d, c = problem.disjunctions[self.rows], problem.bounds[self.rows]
        first = e[d[:, 0]] - e[d[:, 1]] <= c[:, 0] + 1e-9
        x[self.n_holds:self.n_holds + len(self.rows)] = np.where(first, 0.0, 1.0)
        if len(self.cost) > self.n_holds + len(self.rows):
            x[-1] = float(e[problem.end_events].max())
        return x


@dataclass(frozen=True)
class _Differences:
    """How an event difference ``E[x] - E[y]`` reads in holds, and how far holds can move
    it (each at most ``cap``, all together at most ``total``)."""

    const: np.ndarray
    first: np.ndarray
    last: np.ndarray
    cap: float
    total: float

    def split(self, x: int, y: int) -> tuple[range, range, float]:
        """Holds that delay only ``x``, only ``y``, and the constants' difference."""
        first, last = self.first, self.last
        lo, hi = max(first[x], first[y]), min(last[x], last[y])
        if lo < hi:  # a shared run cancels
            xs = [i for i in range(first[x], last[x]) if not lo <= i < hi]
            ys = [i for i in range(first[y], last[y]) if not lo <= i < hi]
        else:
            xs, ys = range(first[x], last[x]), range(first[y], last[y])
        return xs, ys, float(self.const[x] - self.const[y])

    def most(self, holds) -> float:
        """The most ``holds`` can sum to."""
        return min(self.total, self.cap * len(holds)) if len(holds) else 0.0


@dataclass
class _Rows:
    """The MILP's rows as they are added: columns, coefficients and bounds of each (a hold
    column's coefficient is ``scale``, or ``-scale`` on the ``y`` side)."""

    scale: float
    cols: list[list[int]] = field(default_factory=list)
    vals: list[list[float]] = field(default_factory=list)
    lo: list[float] = field(default_factory=list)
    hi: list[float] = field(default_factory=list)

    def add(self, xs, ys, extra_cols=(), extra_vals=(), lo=-math.inf, hi=math.inf) -> None:
        self.cols.append([*xs, *ys, *extra_cols])
        self.vals.append([self.scale] * len(xs) + [-self.scale] * len(ys) + list(extra_vals))
        self.lo.append(lo)
        self.hi.append(hi)

    def matrix(self, n_cols: int):
        """The rows as a ``scipy.sparse.csr_matrix`` of ``n_cols`` columns."""
        import scipy.sparse as sp

        counts = [len(c) for c in self.cols]
        return sp.csr_matrix(
            (np.array([v for vs in self.vals for v in vs], dtype=float),
             np.array([c for cs in self.cols for c in cs], dtype=np.int64),
             np.r_[0, np.cumsum(counts)].astype(np.int64)), shape=(len(self.cols), n_cols))


def _open_disjunctions(problem: HoldingProblem, diff: _Differences, rows: _Rows):
    """Each disjunction dropped (a side always holds), made a plain row (only one side
    can hold: added to ``rows``) or kept open: ``(kept, forced, sides)``, with per kept
    disjunction its two sides' holds, constants, bounds and big-M."""
    kept: list[int] = []
    forced: list[tuple[int, int]] = []
    sides = []
    for k in range(problem.n_disjunctions):
        x1, y1, x2, y2 = (int(v) for v in problem.disjunctions[k])
        c1, c2 = (float(v) for v in problem.bounds[k])
        a_x, a_y, k1 = diff.split(x1, y1)
        b_x, b_y, k2 = diff.split(x2, y2)
        low1, high1 = k1 - diff.most(a_y), k1 + diff.most(a_x)
        low2, high2 = k2 - diff.most(b_y), k2 + diff.most(b_x)
        if high1 <= c1 or high2 <= c2:
            continue  # one side holds for every assignment within the cap
        can1, can2 = low1 <= c1 + 1e-9, low2 <= c2 + 1e-9
        if can1 != can2:  # only one side can hold: a plain row
            side = 0 if can1 else 1
            xs, ys, kc, c = (a_x, a_y, k1, c1) if can1 else (b_x, b_y, k2, c2)
            rows.add(xs, ys, hi=c - kc)
            forced.append((k, side))
            continue
        kept.append(k)
        sides.append((a_x, a_y, k1, c1, high1 - c1, b_x, b_y, k2, c2, high2 - c2))
    return kept, forced, sides


def _add_ordering_rows(problem: HoldingProblem, rows: _Rows, kept: list[int],
                       n_h: int) -> None:
    """Binaries of one set of events are monotone in the order of their bounds."""
    groups: dict[tuple, list[int]] = {}
    for number, k in enumerate(kept):
        groups.setdefault(tuple(problem.disjunctions[k].tolist()), []).append(number)
    for members in groups.values():
        if len(members) < 2:
            continue
        members.sort(key=lambda n: problem.bounds[kept[n], 0])
        for b, a in zip(members[:-1], members[1:], strict=True):
            if problem.bounds[kept[a], 1] <= problem.bounds[kept[b], 1]:
                rows.add((), (), (n_h + a, n_h + b), (1.0, -1.0), hi=0.0)  # z_a <= z_b


def _add_linear_rows(problem: HoldingProblem, rows: _Rows, diff: _Differences) -> bool:
    """The sortie rows; whether a constant one (no hold in it) is broken."""
    infeasible = False
    for (x, y), bound in zip(problem.linear, problem.linear_bounds, strict=True):
        xs, ys, kc = diff.split(int(x), int(y))
        if not len(xs) and not len(ys):
            infeasible |= kc > bound + 1e-9
            continue
        rows.add(xs, ys, hi=float(bound) - kc)
    return infeasible


def holding_milp(problem: HoldingProblem, total_cap: float | None = None) -> HoldingMilp:
    """The MILP of ``problem`` (see the module notes); ``total_cap`` is the total hold of a
    known feasible assignment (priority planning's), or ``None``.

    Rows come in a fixed order: plain rows of one-sided disjunctions, the two rows of each
    open one, the ordering rows, sortie rows, the total-hold cap, the makespan rows.
    """
    n_h = problem.n_holds
    grid = problem.mode == "grid"
    scale = problem.dt_s if grid else 1.0
    cap = problem.hold_cap_s if math.isfinite(problem.hold_cap_s) else 2.0 * max(
        problem.horizon_s, 1.0)
    total = math.inf if total_cap is None else float(total_cap) + 1e-6
    diff = _Differences(problem.event_const, problem.event_first, problem.event_last, cap,
                        total)
    rows = _Rows(scale)
    kept, forced, sides = _open_disjunctions(problem, diff, rows)
    n_z = len(kept)
    weighted = bool(problem.makespan_weight and len(problem.end_events))
    n_cols = n_h + n_z + int(weighted)
    for number, (a_x, a_y, k1, c1, m1, b_x, b_y, k2, c2, m2) in enumerate(sides):
        z = n_h + number
        rows.add(a_x, a_y, (z,), (-m1,), hi=c1 - k1)  # z = 0: side 1
        rows.add(b_x, b_y, (z,), (m2,), hi=c2 - k2 + m2)  # z = 1: side 2
    _add_ordering_rows(problem, rows, kept, n_h)
    infeasible = _add_linear_rows(problem, rows, diff)
    if math.isfinite(total) and n_h:
        rows.add(range(n_h), (), hi=total)
    if weighted:
        for e in problem.end_events:
            xs, ys, kc = diff.split(int(e), 0)
            rows.add(xs, ys, (n_cols - 1,), (-1.0,), hi=-kc)
    cost = np.zeros(n_cols)
    cost[:n_h] = scale
    if weighted:
        cost[-1] = problem.makespan_weight
    col_lo = np.zeros(n_cols)
    col_hi = np.r_[np.full(n_h, math.floor(cap / scale + 1e-9) if grid else cap),
                   np.ones(n_z), np.full(int(weighted), math.inf)]
    integer = np.r_[np.full(n_h, grid), np.ones(n_z, dtype=bool),
                    np.zeros(int(weighted), dtype=bool)]
    return HoldingMilp(cost, rows.matrix(n_cols), np.array(rows.lo), np.array(rows.hi),
                       col_lo, col_hi, integer, n_h, scale, np.array(kept, dtype=np.int64),
                       tuple(forced), infeasible)


def _known_holds(problem: HoldingProblem, incumbent, time_limit_s: float | None,
                 work: WorkLimit | None) -> np.ndarray | None:
    """Feasible holds known before the solve: ``incumbent`` if it keeps every row, else
    priority planning's (``None`` without either)."""
    if incumbent is not None:
        incumbent = np.asarray(incumbent, dtype=float)
        if check_holds(problem, incumbent, tol=1e-6)[0]:
            return incumbent
    # priority planning's total hold bounds the optimum's: tighter windows and big-M
    # (under a work limit it has the whole time: one deadline, see by_parts)
    first = greedy.solve_one(problem, stop=time_limit(
        None if time_limit_s is None else
        time_limit_s if work is not None else GREEDY_SHARE * time_limit_s))
    if first.holds_s is not None and first.is_feasible():
        return np.array(first.holds_s)
    return None


def _holds_of(problem: HoldingProblem, milp: HoldingMilp, x: np.ndarray) -> np.ndarray:
    """The holds (s) of the MILP's column values (whole steps in grid mode)."""
    holds = np.maximum(x[:milp.n_holds], 0.0) * milp.hold_scale
    if problem.mode == "grid":
        holds = np.rint(holds / problem.dt_s) * problem.dt_s
    return holds


def solve_one(problem: HoldingProblem, config: MilpConfig | None = None, *,
              solver: str = "highs", seed: int = 0,
              stop: StoppingCriterion | None = None, incumbent=None) -> Result:
    """One MILP of the whole of ``problem`` solved by ``solver`` (``highs`` or ``cbc``).

    The registry solves by parts around it
    (:func:`~mctp.solvers.lower.by_parts.solve_by_parts`). ``seed`` is unused (both
    solvers run on their defaults); ``stop``'s time limit covers priority planning, the
    model and the solver. ``incumbent``: feasible holds known beforehand (row
    generation's best so far); their total caps the model instead of priority
    planning's, and HiGHS gets it as its objective cutoff (``objective_bound``, just below
    it), so that it searches only for better holds: should it find none, the incumbent
    is the optimum. (A cutoff, not a MIP start: see :data:`MIP_START`.)
    """
    if solver not in ("highs", "cbc"):
        raise InputError(f"unknown MILP solver '{solver}'; choose from: highs, cbc")
    config = config or MilpConfig()
    time_limit_s = None if stop is None else stop.time_limit_s
    work = None if stop is None else stop.work_limit
    start = time.perf_counter()
    if problem.n_holds == 0:
        return lower_result(solver, (), "optimal", 0.0, 0.0, 0.0)
    warm = _known_holds(problem, incumbent, time_limit_s, work)
    total_cap = None if warm is None or problem.makespan_weight else problem.objective(warm)
    milp = holding_milp(problem, total_cap)
    if milp.infeasible:
        return lower_result(solver, None, "infeasible", time.perf_counter() - start,
                            message="a sortie is over the endurance with no hold at all")
    left = None if time_limit_s is None else max(time_limit_s - (time.perf_counter() - start),
                                                 1e-3)
    cutoff = None
    if solver == "highs":
        start_x = None if warm is None or not MIP_START else milp.start(problem, warm)
        if warm is not None and start_x is None:
            value = problem.objective(warm)
            cutoff = value - max(config.mip_gap * abs(value), CUTOFF_ABS_S)
        state, x, bound = _run_highs(milp, start_x, left, config.mip_gap, cutoff, work)
    else:
        state, x, bound = _run_cbc(milp, left, config.mip_gap, work)
    runtime = time.perf_counter() - start
    stopped = "iteration_limit" if state == "work_limit" else "time_limit"
    if state == "infeasible" and cutoff is not None:
        # nothing better than the incumbent, within the gap: it is the optimum
        value = problem.objective(warm)
        return lower_result(solver, warm.tolist(), "optimal", runtime, value, value,
                            extras={"incumbent_optimal": True})
    if state == "infeasible":
        return lower_result(solver, None, "infeasible", runtime, message="no hold assignment "
                            "avoids every conflict within the hold cap")
    optimal = state == "optimal"
    holds = None if x is None else _holds_of(problem, milp, x)
    ok, broken = (False, []) if holds is None else check_holds(problem, holds, tol=1e-5)
    if holds is None or (not ok and not optimal):  # none, or an aborted run's broken point
        reached = "time limit" if stopped == "time_limit" else "work limit"
        if warm is not None:  # the incumbent or priority planning's holds are feasible
            return lower_result(solver, warm.tolist(), stopped, runtime,
                                problem.objective(warm), bound, f"{reached} reached: "
                                "the best holds known before the solve")
        return lower_result(solver, None, stopped, runtime,
                            message="no feasible hold found")
    value = problem.objective(holds)
    if warm is not None and not optimal and problem.objective(warm) < value:
        holds, value = warm, problem.objective(warm)
    return lower_result(solver, holds.tolist(), "optimal" if optimal and ok else (
        "error" if not ok else stopped), runtime, value, value if optimal else bound,
        "" if ok else f"{len(broken)} disjunctions broken by the solution", feasible=ok)


def _quiet_highs():
    """A ``highspy.Highs`` with its output off.

    HiGHS writes its banner to the process's standard output when the first instance is
    made, before any option can be set; that would break ``--json`` output and clutter
    every command, so the standard output descriptor is pointed at the null device while
    the instance is made.
    """
    import os
    import sys

    import highspy

    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            h = highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    h.setOptionValue("output_flag", False)
    return h


def _run_highs(milp: HoldingMilp, start: np.ndarray | None, time_limit_s: float | None,
               mip_gap: float, cutoff: float | None = None, work: WorkLimit | None = None
               ) -> tuple[str, np.ndarray | None, float | None]:
    """Solve with highspy: ``(optimal|infeasible|stopped|work_limit, column values or None,
    bound)``.

    ``cutoff``: only solutions below it are sought (``infeasible``: none is). ``work``: at
    most ``work.nodes`` branch-and-bound nodes (``work_limit`` when that stopped it), and
    without the RINS and RENS sub-MIP heuristics (:data:`WORK_LIMIT_HIGHS_OPTIONS`).
    """
    import highspy

    h = _quiet_highs()
    h.setOptionValue("mip_rel_gap", float(mip_gap))
    if work is not None:
        h.setOptionValue("mip_max_nodes", int(work.nodes))
        for name, value in WORK_LIMIT_HIGHS_OPTIONS.items():
            h.setOptionValue(name, value)
    if cutoff is not None:
        h.setOptionValue("objective_bound", float(cutoff))
    # rows within 1e-8 s (the default 1e-6 can leave a row just outside check_holds)
    h.setOptionValue("mip_feasibility_tolerance", 1e-8)
    if time_limit_s is not None:
        h.setOptionValue("time_limit", float(time_limit_s))
    lp = highspy.HighsLp()
    lp.num_col_ = len(milp.cost)
    lp.num_row_ = milp.matrix.shape[0]
    lp.col_cost_ = milp.cost
    lp.col_lower_ = milp.col_lo
    lp.col_upper_ = milp.col_hi
    lp.row_lower_ = np.where(np.isfinite(milp.row_lo), milp.row_lo, -highspy.kHighsInf)
    lp.row_upper_ = np.where(np.isfinite(milp.row_hi), milp.row_hi, highspy.kHighsInf)
    lp.col_upper_ = np.where(np.isfinite(milp.col_hi), milp.col_hi, highspy.kHighsInf)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.start_ = milp.matrix.indptr
    lp.a_matrix_.index_ = milp.matrix.indices
    lp.a_matrix_.value_ = milp.matrix.data
    lp.a_matrix_.num_col_ = lp.num_col_
    lp.a_matrix_.num_row_ = lp.num_row_
    lp.integrality_ = [highspy.HighsVarType.kInteger if v else highspy.HighsVarType.kContinuous
                       for v in milp.integer]
    h.passModel(lp)
    if start is not None:
        solution = highspy.HighsSolution()
        solution.col_value = list(map(float, start))
        solution.value_valid = True
        h.setSolution(solution)
    h.run()
    status = h.getModelStatus()
    info = h.getInfo()
    bound = float(info.mip_dual_bound) if math.isfinite(info.mip_dual_bound) else None
    if status in (highspy.HighsModelStatus.kInfeasible,
                  highspy.HighsModelStatus.kObjectiveBound):
        return "infeasible", None, None
    has = info.primal_solution_status == 2  # feasible
    x = np.array(h.getSolution().col_value) if has else None
    state = "optimal" if status == highspy.HighsModelStatus.kOptimal else "stopped"
    if work is not None and status == highspy.HighsModelStatus.kSolutionLimit:
        state = "work_limit"  # mip_max_nodes (the only solution-type limit set)
    return state, x, bound


def _run_cbc(milp: HoldingMilp, time_limit_s: float | None, mip_gap: float,
             work: WorkLimit | None = None) -> tuple[str, np.ndarray | None, float | None]:
    """Solve with CBC through Pyomo, on a model built from the arrays (``work``: at most
    ``work.nodes`` nodes, ``maxNodes``; ``work_limit`` when that stopped it)."""
    import pyomo.environ as pyo
    from pyomo.opt import TerminationCondition

    exe = cbc_executable()
    if exe is None:
        raise InputError("lower solver 'cbc' needs a CBC executable on PATH or PuLP "
                         "installed (pip install pulp)")
    m = pyo.ConcreteModel()
    n = len(milp.cost)
    m.x = pyo.Var(range(n))
    for j in range(n):
        m.x[j].setlb(float(milp.col_lo[j]))
        m.x[j].setub(float(milp.col_hi[j]) if math.isfinite(milp.col_hi[j]) else None)
        m.x[j].domain = pyo.Integers if milp.integer[j] else pyo.Reals
    a = milp.matrix

    def rule(mm, r):
        lo, hi = a.indptr[r], a.indptr[r + 1]
        expr = sum(float(v) * mm.x[int(j)] for j, v in zip(a.indices[lo:hi], a.data[lo:hi],
                                                           strict=True))
        low = milp.row_lo[r] if math.isfinite(milp.row_lo[r]) else None
        high = milp.row_hi[r] if math.isfinite(milp.row_hi[r]) else None
        return (low, expr, high)

    m.rows = pyo.Constraint(range(a.shape[0]), rule=rule)
    m.obj = pyo.Objective(expr=sum(float(milp.cost[j]) * m.x[j] for j in range(n)
                                   if milp.cost[j]))
    opt = pyo.SolverFactory("cbc", executable=exe)
    options = {"ratioGap": mip_gap}
    if time_limit_s is not None:
        options["sec"] = float(time_limit_s)
    if work is not None:
        options["maxNodes"] = int(work.nodes)
    res = opt.solve(m, options=options, load_solutions=False)
    term = res.solver.termination_condition
    if _cbc_proved_infeasible(res):
        return "infeasible", None, None
    bound = getattr(res.problem, "lower_bound", None)
    bound = float(bound) if bound is not None and math.isfinite(float(bound)) else None
    if len(res.solution) == 0:
        return "stopped", None, bound
    m.solutions.load_from(res)
    x = np.array([pyo.value(m.x[j]) if m.x[j].value is not None else 0.0 for j in range(n)])
    return ("optimal" if term == TerminationCondition.optimal else _cbc_stop(term, work)), x, \
        bound


def _cbc_proved_infeasible(res) -> bool:
    """Whether CBC proved the problem infeasible: an infeasible termination that is not
    an aborted run (CBC cut by its time limit early, before its first LP ended, can come
    back through Pyomo as infeasible with the status ``aborted``: nothing is proven)."""
    from pyomo.opt import SolverStatus, TerminationCondition

    return (res.solver.termination_condition in (TerminationCondition.infeasible,
                                                 TerminationCondition.infeasibleOrUnbounded)
            and res.solver.status != SolverStatus.aborted)


def _cbc_stop(term, work: WorkLimit | None) -> str:
    """``work_limit`` when CBC stopped on its node limit (Pyomo reports it as an
    evaluation or iteration limit), else ``stopped``."""
    from pyomo.opt import TerminationCondition

    limits = (TerminationCondition.maxEvaluations, TerminationCondition.maxIterations)
    return "work_limit" if work is not None and term in limits else "stopped"
