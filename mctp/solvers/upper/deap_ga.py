"""The paper's genetic algorithm (section 3.3.1) on DEAP, with a numba decoder.

Chromosome: two layers over the tasks, the visiting ``order`` (a permutation) and the
``alloc`` layer (the station whose drone serves the task at each position). Operators
(paper, Figs. 7-8): two-point crossover with duplicate repair on the order (DEAP's
partially matched crossover, a two-point crossover that repairs duplicates) and
two-point crossover on the allocation; two-point swap mutation of the order and
allocation mutation (a gene set to another drone). Tournament selection with elitism.
The whole population is decoded in one numba call (:mod:`.decoder`). From 101 to 200
tasks (:mod:`.ga_budget`) the crossover is route exchange instead
(:mod:`.route_crossover`, ``crossover=routes``): a child is one parent with a few of
the other's neighbouring drones' routes put in, so it starts near its parents.

Memetic additions (the paper's GA alone stalls above OR-Tools at city scale and misses
MILP optima on small cases): every generation the ``memetic`` best
*distinct* individuals get an iterated local search (:mod:`.local_search`: 2-opt,
Or-opt that may empty or open a drone, swaps and 2-opt* between the drones' routes, on
granular neighbourhoods of ``neighbours`` nearest tasks, then ``ils_iterations`` rounds
of perturbation and descent) and a share ``offspring_ls`` of the offspring a descent;
an improved chromosome replaces the individual when its decoded F is no worse
(Lamarckian). A fleet mutation (``fleet_mut_prob``) empties a drone or gives an idle
one a run of another's tasks. After ``restart_generations`` generations without a
better plan the population but the elite is drawn afresh. No step depends on the
number of generations or the time limit: with the same seed a larger budget runs the
same trajectory further, so it never returns a worse plan.

Parameters (:class:`DeapConfig`, ``--param KEY=VALUE``): ``population`` (100),
``generations`` (200), ``cx_prob`` (0.8), ``mut_prob`` (0.3), ``alloc_mut_prob``
(0.2), ``fleet_mut_prob`` (0.1), ``tournament`` (3), ``elite`` (2), ``memetic`` (2),
``ils_iterations`` (5; 0 is a plain descent), ``offspring_ls`` (0.3), ``neighbours``
(20), ``restart_generations`` (40; 0: never), ``stall_generations`` (none: stop after
that many generations without improvement), ``hold_elite`` (2), ``hold_from`` (1),
``crossover`` (``paper`` or ``routes``), ``workers`` (threads for a generation's local
searches: they are drawn, seeds included, in the order of one thread and run side by
side, so the plan is the same whatever the number; default none: two, if the process
may run on two cores, above :data:`THREADS_FROM_TASKS` tasks, else one; see
:func:`search_workers`). The defaults of
``population``, ``generations``, ``offspring_ls``, ``crossover`` and ``neighbours`` are
those up to 100 tasks; above, they change with the size (:mod:`.ga_budget`,
:func:`resolved_config`).

The bilevel loop (paper section 4.2): given a ``hold_oracle`` (a callable from an
:class:`~mctp.models.upper.AllocationPlan` to its holds ``{(route, position): s}``, or
``None`` when no conflict-free holds exist; :func:`mctp.pipeline.bilevel.solve` builds it from the
lower level), the ``hold_elite`` best individuals of every generation from ``hold_from``
on are re-scored with their holds (f4 and the longer makespan f3) before
selection and elitism; the others keep the hold-free F, a lower bound of their true F. Beyond the
``hold_elite``, up to as many again are re-scored while a hold-free F is still the best
of the generation.
The best plan is chosen by the true F. Without an oracle holds are not considered.
Generations before ``hold_from`` (by default the initial population alone) search on
hold-free F, their holds unknown: random plans' holding problems are the largest (an
order of magnitude more disjunctions than after one generation's local search) and none
of them is the best plan for long.

Time limit (``stop`` with a wall-clock limit): checked before each generation and, within
one, before each memetic search, each offspring descent (when it is drawn and again when it
starts) and each oracle call; past it the
generation is cut short (the searches left are skipped, its individuals decoded) and no
oracle call is begun (an individual whose holds are unknown keeps its hold-free F, marked
as not true, and becomes the best plan only if no plan has a true F); an oracle may raise
:class:`~mctp.errors.OutOfTimeError` for the same effect. So the run overruns the limit
by at most one step under way: one step of an oracle call
(:class:`mctp.pipeline.oracle.HoldOracle`:
a build checks the deadline as it goes, its solves are cut to the time left) or one
iterated local search per worker. Without a limit nothing changes.
"""

from __future__ import annotations

import dataclasses
import os
import random
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from mctp.errors import InputError, OutOfTimeError
from mctp.models.upper import AllocationPlan, AllocationProblem, UavRoute, evaluate
from mctp.solvers.results import Result
from mctp.solvers.stop import MaxIterations, NoImprovement, NoLimit, StoppingCriterion
from mctp.solvers.upper import decoder, ga_budget, local_search, locality, route_crossover
from mctp.support.progress import progress_steps

#: Above this many tasks ``workers`` defaults to two threads (:func:`search_workers`).
THREADS_FROM_TASKS = 100


@dataclass(frozen=True)
class DeapConfig:
    """The GA's parameters (``--param KEY=VALUE``); see the module docstring."""

    population: int | None = None  # None: by size (ga_budget.sized_defaults)
    generations: int | None = None
    cx_prob: float = 0.8
    mut_prob: float = 0.3
    alloc_mut_prob: float = 0.2
    fleet_mut_prob: float = 0.1
    tournament: int = 3
    elite: int = 2
    memetic: int = 2
    ils_iterations: int = 5
    offspring_ls: float | None = None
    restart_generations: int = 40
    neighbours: int | None = None  # None: by size (20; 12 from 101 to 200 tasks)
    stall_generations: int | None = None
    hold_elite: int = 2
    hold_from: int = 1
    crossover: str | None = None  # "paper" | "routes"; None: by size (ga_budget)
    workers: int | None = None  # local-search threads (same plan); None: search_workers

    def __post_init__(self) -> None:
        if (self.population is not None and self.population < 2) or \
                (self.generations is not None and self.generations < 0):
            raise InputError("deap: population must be >= 2 and generations >= 0")
        if self.offspring_ls is not None and not 0.0 <= float(self.offspring_ls) <= 1.0:
            raise InputError(f"deap: offspring_ls must be in [0, 1], got {self.offspring_ls}")
        if self.neighbours is not None and self.neighbours < 1:
            raise InputError(f"deap: neighbours must be >= 1, got {self.neighbours}")
        if self.hold_from < 0:
            raise InputError(f"deap: hold_from must be >= 0, got {self.hold_from}")
        if self.crossover is not None and self.crossover not in ("paper", "routes"):
            raise InputError(f"deap: crossover must be paper or routes, got "
                             f"{self.crossover!r}")


class DecoderData:
    """The problem's arrays in the decoder's layout, tasks renumbered for locality
    (:func:`~.locality.locality_order`; chromosomes use that numbering, plans do not)."""

    def __init__(self, problem: AllocationProblem) -> None:
        m = problem.n_stations
        self.m = m
        self.task_order = locality.locality_order(problem.time_s, m)
        terminals = np.concatenate([np.arange(m), m + self.task_order])
        self.terminal = terminals  # internal terminal -> the problem's
        self.time = np.ascontiguousarray(problem.time_s[np.ix_(terminals, terminals)],
                                         dtype=np.float64)
        self.dist = np.ascontiguousarray(problem.distance_m[np.ix_(terminals, terminals)],
                                         dtype=np.float64)
        self.work = np.ascontiguousarray(problem.work_s[self.task_order], dtype=np.float64)
        self.endurance = float(min(problem.endurance_s, 1e300))
        self.swap = float(problem.swap_s)
        self.closed = bool(problem.closed)
        self.min_uavs, self.max_uavs = int(problem.min_uavs), int(problem.max_uavs)
        w = problem.weights
        self.q = np.array([w.q1, w.q2, w.q3], dtype=np.float64)
        self.scales = np.array([1.0, problem.distance_scale, problem.time_scale],
                               dtype=np.float64)
        self._arrays = decoder.ProblemArrays(self.time, self.dist, self.work, self.endurance,
                                             self.swap, self.m, self.closed, self.min_uavs,
                                             self.max_uavs, self.q, self.scales)

    def args(self) -> decoder.ProblemArrays:
        """The decoder's and the local search's view of the problem (made once)."""
        return self._arrays

    def fitness(self, orders: np.ndarray, allocs: np.ndarray) -> np.ndarray:
        """F of every chromosome (rows), hold-free."""
        return decoder.decode_population(orders, allocs, self.args())

    def plan(self, order: np.ndarray, alloc: np.ndarray) -> AllocationPlan:
        """The plan a chromosome decodes to, in the problem's task numbering."""
        _, stops, n_stops, ends = decoder.decode_plan(order, alloc, self.args())
        routes = [UavRoute(d, tuple(int(self.terminal[v]) for v in stops[d, :n_stops[d]]),
                           int(ends[d]))
                  for d in range(self.m) if n_stops[d] > 0]
        return AllocationPlan(tuple(routes))


def resolved_config(config: DeapConfig | None, n_tasks: int) -> DeapConfig:
    """``config`` with the size-dependent defaults filled in (:mod:`.ga_budget`)."""
    config = config or DeapConfig()
    sized = ga_budget.sized_defaults(n_tasks)
    return dataclasses.replace(config, **{k: v for k, v in sized.items()
                                          if getattr(config, k) is None})


def _initial_alloc(rng: random.Random, n: int, m: int, k: int) -> list[int]:
    """An allocation over ``k`` random drones, every one of them with a task."""
    drones = rng.sample(range(m), k)
    alloc = [drones[i % k] for i in range(n)]
    rng.shuffle(alloc)
    return alloc


def solve(problem: AllocationProblem, config: DeapConfig | None = None, *, seed: int = 0,
          stop: StoppingCriterion | None = None, progress: bool = False, hold_oracle=None
          ) -> Result:
    """Run the GA; return the best plan re-scored by :func:`evaluate`.

    Parameters
    ----------
    problem
        The upper level.
    config
        See the module docstring (default :class:`DeapConfig`).
    seed
        Seed of every random choice; the same seed gives the same plan.
    stop
        Checked once per generation (after the GA's own ``generations`` and
        ``stall_generations``): when it fires the best plan so far is returned with its
        reason as the termination (``time_limit`` for a wall-clock limit). Its
        wall-clock limit (:attr:`~mctp.solvers.stop.StoppingCriterion.time_limit_s`),
        counted from the call, is also checked within a generation (module docstring).
    progress
        Show a progress bar over the generations.
    hold_oracle
        The lower level in the loop (see the module docstring); ``None``: no holds.
    """
    cfg = resolved_config(config, problem.n_tasks)
    start = time.perf_counter()
    rng = random.Random(seed)
    with _operator_random(random.Random(seed), cfg.crossover == "paper"), \
            _search_pool(search_workers(cfg.workers, problem.n_tasks)) as pool:
        return _GaRun(problem, cfg, rng, start, stop or NoLimit(), progress, hold_oracle,
                      pool).run()


def search_workers(workers: int | None, n_tasks: int) -> int:
    """The number of local-search threads: ``workers``, or by default (``None``) two
    when the instance has more than :data:`THREADS_FROM_TASKS` tasks and the process may
    run on two cores or more, else one.

    In ``mctp solve`` the second core is idle while the GA runs (the flight data's
    workers are done), and above 100 tasks a generation's searches are long enough
    (tens of ms each) for the second thread to pay in wall time; the plan is the same
    either way (``benchmarks/solve_stage.py`` compares ``plan_sha``).

    Raises
    ------
    InputError
        ``workers`` is not ``None`` nor an integer >= 1.
    """
    if workers is None:
        return min(2, _usable_cores()) if n_tasks > THREADS_FROM_TASKS else 1
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InputError(f"deap: workers must be an integer >= 1, got {workers!r}")
    return workers


def _usable_cores() -> int:
    """The cores this process may run on (its CPU affinity where the system has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


@contextmanager
def _search_pool(workers: int):
    """A thread pool of ``workers`` threads for a generation's local searches, or ``None``
    (one thread); ``workers`` from :func:`search_workers`.

    Two threads side by side each run slower than one alone, so they pay in wall time
    when the second core is idle and about break even when it is busy.
    """
    count = workers
    if count == 1:
        yield None
        return
    with ThreadPoolExecutor(max_workers=count, thread_name_prefix="mctp-ls") as pool:
        yield pool


@contextmanager
def _operator_random(generator: random.Random, paper: bool = True):
    """Let DEAP's crossover operators draw from ``generator`` while the GA runs.

    They call the ``random`` module's functions, the process-wide generator, which other
    threads may draw from too (Dask workers' heartbeats do), and which seeding would
    reset for the caller; a generator of our own keeps a seed's plan the same anywhere.
    Without the ``paper`` crossover DEAP's operators are not used (nor imported).
    """
    if not paper:
        yield
        return
    from deap.tools import crossover

    saved = crossover.random
    crossover.random = generator
    try:
        yield
    finally:
        crossover.random = saved


class _GaRun:
    """One run of the GA of :func:`solve`: its problem, generators, pools and the
    oracle's verdicts; :meth:`run` is the generation loop.

    ``cfg`` is the resolved config (:func:`resolved_config`), checked by
    :class:`DeapConfig`; ``pool``: threads for the local searches (:func:`_search_pool`).
    """

    def __init__(self, problem: AllocationProblem, cfg: DeapConfig, rng: random.Random,
                 start: float, timer: StoppingCriterion, progress: bool, hold_oracle,
                 pool=None) -> None:
        self.problem, self.cfg, self.rng, self.start = problem, cfg, rng, start
        self.timer, self.progress, self.hold_oracle, self.pool = timer, progress, hold_oracle, pool
        self.data = data = DecoderData(problem)
        self.n, self.m = n, m = problem.n_tasks, problem.n_stations
        self.lo, self.hi = problem.min_uavs, min(problem.max_uavs, n)
        self.neighbours = local_search.granular_neighbours(data.time, m, cfg.neighbours)
        near_stations = local_search.station_neighbours(data.time, m, cfg.neighbours)
        # stations by mean flight time from each station, nearest first (itself first)
        st = data.time[:m, :m] + data.time[:m, :m].T
        np.fill_diagonal(st, -1.0)
        self.near_station = np.argsort(st, axis=1, kind="stable")
        self.wd_wt = (float(data.q[1] / data.scales[1]), float(data.q[2] / data.scales[2]))
        self.legs = local_search.Legs(data.time, data.dist, data.work, m)
        self.true_f: dict[tuple, float] = {}  # the oracle's verdicts, by chromosome
        self.hold_elite = cfg.hold_elite if hold_oracle is not None else 0
        # the wall-clock limit, if any (perf_counter time): checked inside a generation
        # too, between its steps, so that one slow generation cannot overrun it far
        limit_s = timer.time_limit_s
        self.deadline = None if limit_s is None else start + float(limit_s)
        self.shared = (data.args(), local_search.Neighbours(self.neighbours, near_stations))
        self.own = threading.local()

    # ------------------------------------------------------------------ variation

    def new_individual(self) -> list:
        """A random chromosome over a random number of drones within the fleet bounds."""
        order = list(range(self.n))
        self.rng.shuffle(order)
        return [order, _initial_alloc(self.rng, self.n, self.m,
                                      self.rng.randint(self.lo, self.hi))]

    def exchange(self, a: list, b: list) -> list:
        """Route exchange: A with the routes of a few of B's neighbouring drones."""
        rng, m = self.rng, self.m
        flying_b = set(b[1])
        centre = rng.choice(sorted(flying_b))
        count = rng.randint(1, max(1, len(flying_b) // 3))
        take = np.zeros(m, dtype=np.bool_)
        for d in self.near_station[centre]:
            if d in flying_b:
                take[d] = True
                count -= 1
                if count == 0:
                    break
        order, alloc = route_crossover.route_exchange(
            (np.array(a[0], dtype=np.int64), np.array(a[1], dtype=np.int64)),
            (np.array(b[0], dtype=np.int64), np.array(b[1], dtype=np.int64)), take,
            self.legs, *self.wd_wt, self.neighbours)
        return [order.tolist(), alloc.tolist()]

    def crossover(self, a: list, b: list) -> None:
        """Cross ``a`` and ``b`` in place (route exchange, or the paper's operators)."""
        if self.cfg.crossover == "routes":
            child_a, child_b = self.exchange(a, b), self.exchange(b, a)
            a[:], b[:] = child_a, child_b
            return
        from deap import tools

        tools.cxPartialyMatched(a[0], b[0])
        tools.cxTwoPoint(a[1], b[1])

    def mutate(self, ind: list) -> None:
        """Swap two tasks of the order, move a task to another drone, change the fleet,
        each with its probability."""
        rng, n, cfg = self.rng, self.n, self.cfg
        if n >= 2 and rng.random() < cfg.mut_prob:
            i, j = rng.sample(range(n), 2)
            ind[0][i], ind[0][j] = ind[0][j], ind[0][i]
        if rng.random() < cfg.alloc_mut_prob:
            ind[1][rng.randrange(n)] = rng.randrange(self.m)
        if rng.random() < cfg.fleet_mut_prob:
            self.fleet_mutation(ind[1])

    def fleet_mutation(self, alloc: list) -> None:
        """Empty a drone (its tasks to the others that fly) or open an idle one (it takes
        a run of another drone's tasks): the fleet-size moves one gene at a time rarely
        makes."""
        rng, n, lo, hi = self.rng, self.n, self.lo, self.hi
        flying = sorted(set(alloc))
        idle = [d for d in range(self.m) if d not in flying]
        if len(flying) > max(lo, 1) and (not idle or len(flying) >= hi or rng.random() < 0.5):
            gone = rng.choice(flying)
            others = [d for d in flying if d != gone]
            for pos in range(n):
                if alloc[pos] == gone:
                    alloc[pos] = rng.choice(others)
        elif idle and len(flying) < hi:
            donor = rng.choice(flying)
            mine = [pos for pos in range(n) if alloc[pos] == donor]
            if len(mine) >= 2:
                a = rng.randrange(len(mine) - 1)
                b = rng.randrange(a + 1, len(mine))
                new = rng.choice(idle)
                for pos in mine[a:b]:
                    alloc[pos] = new

    # -------------------------------------------------------------------- scoring

    def out_of_time(self) -> bool:
        """Whether the wall-clock limit, if any, has passed."""
        return self.deadline is not None and time.perf_counter() >= self.deadline

    def with_holds(self, ind: list) -> float | None:
        """The true F of ``ind``; ``None`` past the deadline unless already known."""
        key = (tuple(ind[0]), tuple(ind[1]))
        if key not in self.true_f:
            if self.out_of_time():
                return None
            plan = self.data.plan(np.array(ind[0], dtype=np.int64),
                                  np.array(ind[1], dtype=np.int64))
            try:
                holds = self.hold_oracle(plan)
            except OutOfTimeError:
                return None
            self.true_f[key] = decoder.PENALTY if holds is None else \
                evaluate(self.problem, plan, holds).F
        return self.true_f[key]

    def score(self, pop: list, gen: int) -> tuple[np.ndarray, np.ndarray]:
        """F of every individual, and which of them are true (holds counted).

        Before generation ``hold_from`` none is re-scored; past the deadline only the known
        true F are filled in: an individual the oracle has not seen keeps its hold-free F,
        marked as not true.
        """
        orders = np.array([ind[0] for ind in pop], dtype=np.int64)
        allocs = np.array([ind[1] for ind in pop], dtype=np.int64)
        fit = self.data.fitness(orders, allocs)
        exact = np.ones(len(pop), dtype=bool)
        hold_elite = self.hold_elite
        if hold_elite:
            # the best hold_elite with their holds, then on (at most as many again) until
            # the best F is a true one
            exact[:] = False
            order = np.argsort(fit, kind="stable") if gen >= self.cfg.hold_from else ()
            for count, i in enumerate(order):
                if count >= 2 * hold_elite or fit[i] >= decoder.PENALTY:
                    break
                if count >= hold_elite and (exact & (fit <= fit[i])).any():
                    break
                true = self.with_holds(pop[i])
                if true is not None:
                    fit[i], exact[i] = true, True
        return fit, exact

    # ------------------------------------------------------------- local searches

    def thread_arrays(self) -> tuple:
        """The local search's read-only arguments: the shared ones on the GA's thread, a
        copy per pool thread (numba counts references to an array argument atomically,
        and two threads counting on the same arrays made the searches far slower)."""
        if self.pool is None or threading.current_thread() is threading.main_thread():
            return self.shared
        own = self.own
        if not hasattr(own, "arrays"):
            own.arrays = tuple(type(part)(*(a.copy() if isinstance(a, np.ndarray) else a
                                            for a in part)) for part in self.shared)
        return own.arrays

    def improve(self, ind: list, iterations: int, seed: int) -> list | None:
        """``ind`` improved by a local search (``None`` when the time is up first)."""
        if self.out_of_time():
            return None
        order = np.array(ind[0], dtype=np.int64)
        alloc = np.array(ind[1], dtype=np.int64)
        arrays, near = self.thread_arrays()
        local_search.improve_chromosome(order, alloc, arrays, iterations, seed, near,
                                        self.n > local_search.GRANULAR_TASKS)
        return [order.tolist(), alloc.tolist()]

    def run_searches(self, searches: list) -> list:
        """:meth:`improve` of every ``(individual, iterations, seed)``, in order; on the
        thread pool when there is one (each search is independent of the others and
        releases the GIL, so the answers are those of one thread)."""
        if self.pool is None or len(searches) < 2:
            return [self.improve(*job) for job in searches]
        return list(self.pool.map(lambda job: self.improve(*job), searches))

    # ----------------------------------------------------------------- generations

    def offspring(self, pop: list, fit: np.ndarray, size: int) -> list:
        """``size`` children: tournament winners, crossed in pairs and mutated."""
        cfg, rng = self.cfg, self.rng
        chosen = _tournament(pop, fit, size, cfg.tournament, rng)
        offspring = [_copy(ind) for ind in chosen]
        for a, b in zip(offspring[::2], offspring[1::2], strict=False):
            if rng.random() < cfg.cx_prob:
                self.crossover(a, b)
        for ind in offspring:
            self.mutate(ind)
        return offspring

    def next_population(self, pop: list, fit: np.ndarray, restart: bool) -> list:
        """The next generation: the elite, the memetic searches' improved best and the
        offspring (drawn afresh on a ``restart``), a share of them improved by a descent.

        The local searches are drawn in the order of one thread and run together once
        the offspring are made; past the deadline the searches left are skipped.
        """
        cfg, rng = self.cfg, self.rng
        ranked = _distinct_best(fit, max(cfg.elite, cfg.memetic))
        elite = [_copy(pop[i]) for i in ranked[:cfg.elite]]
        searches = []
        for i in ranked[:cfg.memetic]:
            if self.out_of_time():
                break
            searches.append((pop[i], cfg.ils_iterations, rng.randrange(1 << 62)))
        n_memetic = len(searches)
        size = cfg.population - len(elite) - n_memetic
        if restart:  # the population has converged: keep the elite, draw the rest afresh
            offspring = [self.new_individual() for _ in range(size)]
        else:
            offspring = self.offspring(pop, fit, size)
        chosen_k = []
        n_offspring_ls = int(round(float(cfg.offspring_ls) * cfg.population))
        for k in rng.sample(range(len(offspring)), min(n_offspring_ls, len(offspring))):
            if self.out_of_time():
                break
            searches.append((offspring[k], 0, rng.randrange(1 << 62)))
            chosen_k.append(k)
        improved = self.run_searches(searches)
        elite += [ind for ind in improved[:n_memetic] if ind is not None]
        for k, ind in zip(chosen_k, improved[n_memetic:], strict=True):
            if ind is not None:
                offspring[k] = ind
        return elite + offspring

    def run(self) -> Result:
        """The generation loop; the best plan re-scored by :func:`evaluate`."""
        cfg, timer = self.cfg, self.timer
        timer.start()  # the initial population's re-scoring counts against the limit
        pop = [self.new_individual() for _ in range(cfg.population)]
        fit, exact = self.score(pop, 0)
        best_i, best_rank = _best_of(fit, exact)
        best, best_f = _copy(pop[best_i]), float(fit[best_i])
        history = [(time.perf_counter() - self.start, 0, best_f)]
        termination, gen, last_gain = "iteration_limit", 0, 0
        stop = MaxIterations(cfg.generations)
        if cfg.stall_generations is not None:
            stop = stop | NoImprovement(cfg.stall_generations)
        stop.start()
        for gen in progress_steps(range(1, cfg.generations + 1), "GA generations",
                                  enabled=self.progress):
            if stop(best_f):  # the GA's own budget
                termination = stop.reason
                gen -= 1
                break
            if timer(best_f):  # the caller's stopping criterion
                termination = timer.reason
                gen -= 1
                break
            restart = bool(cfg.restart_generations) and \
                gen - last_gain > cfg.restart_generations
            if restart:
                last_gain = gen
            # past the deadline this generation is cut short (some of its local searches
            # not run, no oracle asked), yet its improved plans are kept: one decode
            pop = self.next_population(pop, fit, restart)
            fit, exact = self.score(pop, gen)
            i, rank = _best_of(fit, exact)
            # a plan scored with its holds beats any whose holds are unknown (a hold-free
            # F: a lower bound, not a plan's score), which beats one the lower level found
            # no holds for
            if (rank, fit[i]) < (best_rank, best_f - 1e-12):
                best, best_f, best_rank = _copy(pop[i]), float(fit[i]), rank
                last_gain = gen
            history.append((time.perf_counter() - self.start, gen, best_f))
            if self.out_of_time():
                termination = timer.reason
                break
        return self.result(best, best_rank, termination, gen, tuple(history))

    def result(self, best: list, best_rank: int, termination: str, gen: int,
               history: tuple) -> Result:
        """The run's :class:`~mctp.solvers.results.Result` for the best chromosome."""
        plan = self.data.plan(np.array(best[0], dtype=np.int64),
                              np.array(best[1], dtype=np.int64))
        evaluation = evaluate(self.problem, plan)
        hold_elite = self.hold_elite
        # infeasible: the evaluator rejects it, or (in the loop) the lower level found no
        # holds
        feasible = evaluation.feasible and not (hold_elite and best_rank == 2)
        return Result("deap", "upper", termination, "feasible" if feasible else "infeasible",
                      plan, evaluation.F, None, time.perf_counter() - self.start, gen,
                      history, "" if evaluation.feasible else "; ".join(evaluation.violations),
                      extras={"holds_known": best_rank == 0} if hold_elite else {},
                      evaluation=evaluation)


def _copy(ind: list) -> list:
    """A copy of a chromosome ``[order, alloc]``."""
    return [list(ind[0]), list(ind[1])]


def _best_of(fit: np.ndarray, exact: np.ndarray) -> tuple[int, int]:
    """Index and rank of the individual to keep (the lower the rank, the better): rank 0,
    the best whose F is true and feasible; else rank 1, the best whose holds are unknown
    (its hold-free F, before ``hold_from`` or past the deadline: not known infeasible, so
    the final lower solve may deconflict it); else rank 2, the best of the rest (the
    lower level found no holds for it, or the decoder rejects it)."""
    for rank, mask in enumerate((exact & (fit < decoder.PENALTY), ~exact)):
        if mask.any():
            return int(np.flatnonzero(mask)[np.argmin(fit[mask])]), rank
    return int(np.argmin(fit)), 2


def _distinct_best(fit: np.ndarray, count: int) -> list[int]:
    """Indices of the ``count`` best individuals with different F."""
    out, last = [], None
    for i in np.argsort(fit, kind="stable"):
        if last is None or fit[i] > last + 1e-12 * (1.0 + abs(last)):
            out.append(int(i))
            last = fit[i]
            if len(out) == count:
                break
    return out


def _tournament(pop: list, fit: np.ndarray, k: int, size: int, rng: random.Random) -> list:
    """``k`` tournament winners (lower F wins), drawn with ``rng``."""
    n = len(pop)
    out = []
    for _ in range(k):
        picks = [rng.randrange(n) for _ in range(size)]
        out.append(pop[min(picks, key=lambda i: fit[i])])
    return out
