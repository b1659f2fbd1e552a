"""The experiment runner: every missing run of a config, in order, in parallel or on Dask.

Runs execute in worker processes (:func:`execute_run`, which keeps a small per-process
cache of each scenario's geometry) and come back to the parent, which alone writes the
plan, appends the record and rewrites ``results.csv`` as each run finishes. A rerun on
the same folder skips every run whose ``run_id`` is already recorded, also one whose plan
was pruned (``"plan_file": null, "plan_pruned": true``: its record is the result).
"""

from __future__ import annotations

import datetime
import logging
import os
import shutil
import socket
import sys
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from mctp.errors import InputError, SolverError
from mctp.experiments.config import ExperimentConfig, RunSpec, with_objective
from mctp.experiments.records import (
    append_record,
    base_record,
    cut_partial_line,
    fill_from_schedule,
    one_line,
    read_records,
    write_plan,
    write_results_csv,
)

log = logging.getLogger(__name__)

#: How many scenarios' geometry a worker process keeps (a real-scale network is large).
GEOMETRY_CACHE_SIZE = 2

_geometry_cache: OrderedDict[str, tuple] = OrderedDict()
_geometry_lock = threading.Lock()


@dataclass(frozen=True)
class RunOutcome:
    """What a worker sends back: the record (without the plan file) and the schedule."""

    record: dict
    schedule: object | None


def _base_scenario(spec: RunSpec):
    """The scenario of ``spec`` before its objective overrides."""
    if spec.scenario.preset is not None:
        from mctp.scenario.presets import scenario_preset

        return scenario_preset(spec.scenario.preset, seed=spec.scenario.seed)
    from mctp.scenario.definition import load_scenario

    return load_scenario(spec.scenario.path)


def _cache_key(spec: RunSpec) -> str:
    return spec.scenario.geometry_key if spec.scenario.path is None else spec.scenario.path


def _cached(key: str) -> tuple | None:
    if key in _geometry_cache:
        _geometry_cache.move_to_end(key)
        return _geometry_cache[key]
    return None


def _store(key: str, entry: tuple) -> None:
    _geometry_cache[key] = entry
    _geometry_cache.move_to_end(key)
    while len(_geometry_cache) > GEOMETRY_CACHE_SIZE:
        _geometry_cache.popitem(last=False)


def base_scenario(spec: RunSpec):
    """The base scenario of ``spec`` (before its objective overrides), cached per process."""
    key = _cache_key(spec)
    with _geometry_lock:
        entry = _cached(key)
        if entry is None:
            entry = (_base_scenario(spec), None)
            _store(key, entry)
        return entry[0]


def scenario_geometry(spec: RunSpec) -> tuple[object, object, float]:
    """The base scenario and flight data of ``spec``, built once per process.

    Returns
    -------
    tuple
        ``(scenario, flight_data, geometry_s)``, ``geometry_s`` being the time spent
        here (0 when cached).
    """
    key = _cache_key(spec)
    with _geometry_lock:
        entry = _cached(key)
        if entry is not None and entry[1] is not None:
            return entry[0], entry[1], 0.0
        from mctp.pipeline.geometry import cached_flight_data_for

        t0 = time.perf_counter()
        scenario = entry[0] if entry is not None else _base_scenario(spec)
        data, _ = cached_flight_data_for(scenario)  # through the on-disk geometry cache
        _store(key, (scenario, data))
        return scenario, data, time.perf_counter() - t0


def snapshot_scenario(folder: Path, spec: RunSpec) -> str:
    """Save the run's scenario (overrides applied) under ``folder/scenarios/``, once.

    Returns
    -------
    str
        The scenario file relative to ``folder``, e.g.
        ``scenarios/preset-paper-virtual-seed-7-q1-0.5-1a2b3c4d/scenario.toml``.
    """
    import hashlib
    import re

    from mctp.scenario.definition import save_scenario

    key = spec.scenario.key
    slug = re.sub(r"[^A-Za-z0-9.]+", "-", key).strip("-")[:80]
    digest = hashlib.sha256(key.encode("utf-8")).hexdigest()[:8]
    relative = f"scenarios/{slug}-{digest}/scenario.toml"
    if not (folder / relative).is_file():
        scenario = with_objective(base_scenario(spec), spec.scenario)
        tmp = folder / f"scenarios/.{slug}-{digest}.tmp"
        shutil.rmtree(tmp, ignore_errors=True)
        save_scenario(scenario, tmp / "scenario.toml")
        target = folder / relative
        if target.parent.exists():  # pragma: no cover - a half-written earlier snapshot
            shutil.rmtree(target.parent)
        os.replace(tmp, target.parent)
    return relative


def execute_run(spec: RunSpec) -> RunOutcome:
    """Run one scenario x solver x seed; never raises for a failed run.

    A run that raises (bad input, no plan found, a solver failure) comes back with
    status ``"error"`` and the message in one line. ``stats.runtime_s`` is the time of
    :func:`mctp.pipeline.bilevel.solve` alone; building the geometry is ``stats.geometry_s`` (0
    when this process had it already).
    """
    from mctp.pipeline.bilevel import solve, solve_modules
    from mctp.pipeline.warmup import warm_upper_kernels
    from mctp.support.kernel_loading import load_later

    warm_upper_kernels(spec.solver.upper)  # first run: compiles beside the geometry
    # else the solve's kernels load while the geometry's workers run (mctp.support.kernel_loading)
    load_later(solve_modules(spec.solver.upper, spec.solver.lower))
    t0 = time.perf_counter()
    runtime_s = None
    record = base_record(spec, spec.scenario.preset or Path(spec.scenario.file).stem)
    schedule = None
    geometry_s = 0.0
    try:
        base, data, geometry_s = scenario_geometry(spec)
        scenario = with_objective(base, spec.scenario)
        record = base_record(spec, scenario.name)
        t_solve = time.perf_counter()
        schedule = solve(scenario, upper=spec.solver.upper, lower=spec.solver.lower,
                         seed=spec.seed, time_limit_s=spec.time_limit_s,
                         params=spec.solver.params_dict or None, flight_data=data)
        runtime_s = time.perf_counter() - t_solve
        fill_from_schedule(record, schedule)
    except Exception as exc:  # noqa: BLE001 - every failure is recorded, the rest go on
        message = one_line(exc) if isinstance(exc, InputError | SolverError) else \
            f"{type(exc).__name__}: {one_line(exc)}"
        record.update(status="error", error=message or type(exc).__name__)
        schedule = None
    if runtime_s is None:  # failed: the time until it did
        runtime_s = time.perf_counter() - t0 - geometry_s
    record["stats"].update(runtime_s=round(runtime_s, 3),
                           geometry_s=round(geometry_s, 3), host=socket.gethostname(),
                           finished_at=datetime.datetime.now(datetime.UTC).isoformat(
                               timespec="seconds"))
    return RunOutcome(record, schedule)


# ------------------------------------------------------------------- executors


def _run_inline(specs: list[RunSpec], notify) -> Iterator[tuple[RunSpec, RunOutcome]]:
    for spec in specs:
        notify("running", spec, None)
        yield spec, execute_run(spec)


def _run_pool(specs: list[RunSpec], workers: int):
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
        futures = {pool.submit(execute_run, spec): spec for spec in specs}
        try:
            for future in as_completed(futures):
                try:
                    yield futures[future], future.result()
                except Exception as exc:  # noqa: BLE001 - a dead worker: not recorded
                    yield futures[future], exc
        finally:
            for future in futures:
                future.cancel()


def _run_dask(specs: list[RunSpec], address: str):
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise InputError("--cluster needs Dask distributed; install it with: "
                         "pip install 'distributed'") from None
    try:
        client = Client(address, timeout="20s")
    except OSError as exc:
        raise InputError(f"--cluster: cannot connect to '{address}': {one_line(exc)}") from None
    try:
        futures = {}
        for spec in specs:
            future = client.submit(execute_run, spec, key=f"mctp-run-{spec.run_id}",
                                   pure=False)
            futures[future.key] = (future, spec)
        for future in as_completed([f for f, _ in futures.values()]):
            spec = futures[future.key][1]
            try:
                yield spec, future.result()
            except Exception as exc:  # noqa: BLE001 - a lost worker: not recorded
                yield spec, exc
            future.release()
    finally:
        client.close()


# ------------------------------------------------------------------------ runner


@dataclass(frozen=True)
class RunSummary:
    """What :func:`run_experiment` did."""

    total: int
    skipped: int
    ok: int
    errors: int
    failed: tuple[str, ...]

    @property
    def complete(self) -> bool:
        """Whether every run of the config is now recorded."""
        return not self.failed


def copy_config(source: str | Path, folder: Path) -> None:
    """Copy the config to ``folder/config.toml``, keeping a different earlier one."""
    target = folder / "config.toml"
    source = Path(source)
    if target.exists():
        if target.read_bytes() == source.read_bytes():
            return
        import hashlib

        digest = hashlib.sha256(target.read_bytes()).hexdigest()[:8]
        os.replace(target, folder / f"config-{digest}.toml")
    shutil.copyfile(source, target)


def run_experiment(config: ExperimentConfig, folder: str | Path, *, workers: int = 1,
                   cluster: str | None = None, config_path: str | Path | None = None,
                   on_event: Callable[[str, RunSpec, dict | None], None] | None = None
                   ) -> RunSummary:
    """Run every run of ``config`` that ``folder`` does not hold yet.

    Parameters
    ----------
    config
        The parsed config.
    folder
        The output folder: ``runs.jsonl``, ``plans/``, ``results.csv``, ``config.toml``.
    workers
        Local worker processes (1: in this process).
    cluster
        Address of a Dask scheduler; runs go there instead of local processes.
    config_path
        The config file, copied to ``folder/config.toml``.
    on_event
        Called as ``on_event("done", spec, record)`` after each run is written,
        ``on_event("lost", spec, None)`` for a run whose worker died (not recorded: a
        rerun retries it) and, when runs go one by one in this process,
        ``on_event("running", spec, None)`` as each starts.
    """
    folder = Path(folder)
    (folder / "plans").mkdir(parents=True, exist_ok=True)
    if config_path is not None:
        copy_config(config_path, folder)
    cut_partial_line(folder)
    records = read_records(folder)
    done = {r["run_id"] for r in records}
    specs = config.runs()
    todo = [s for s in specs if s.run_id not in done]
    scenario_files = {}
    for spec in todo:
        if spec.scenario.key not in scenario_files:
            scenario_files[spec.scenario.key] = snapshot_scenario(folder, spec)
    notify = on_event or (lambda *args: None)
    if cluster is not None:
        outcomes = _run_dask(todo, cluster)
    elif workers > 1 and len(todo) > 1:
        outcomes = _run_pool(todo, min(workers, len(todo)))
    else:
        outcomes = _run_inline(todo, notify)
    ok = errors = 0
    failed: list[str] = []
    for spec, outcome in outcomes:
        if isinstance(outcome, BaseException):
            log.warning("run %s (%s) was lost: %s", spec.run_id, spec.describe(), outcome)
            failed.append(spec.run_id)
            notify("lost", spec, None)
            continue
        record = outcome.record
        record["scenario_file"] = scenario_files[spec.scenario.key]
        if outcome.schedule is not None:
            try:
                record["plan_file"] = write_plan(folder, spec.run_id, outcome.schedule)
            except OSError as exc:
                record.update(status="error", plan_file=None,
                              error=f"cannot write the plan: {one_line(exc)}")
        append_record(folder, record)
        records.append(record)
        write_results_csv(folder, records)
        if record["status"] == "ok":
            ok += 1
        else:
            errors += 1
        notify("done", spec, record)
    if not todo and not (folder / "results.csv").exists():
        write_results_csv(folder, records)
    sys.stdout.flush()
    return RunSummary(total=len(specs), skipped=len(specs) - len(todo), ok=ok, errors=errors,
                      failed=tuple(failed))
