"""Experiment configs: which scenarios, solvers and seeds to run, read from TOML.

A config names scenarios (built-in presets or scenario files), solver pairs and seeds;
every scenario x solver x seed is one run (:class:`RunSpec`). Every value is checked
when the file is read, and a bad one gives one line naming the file and the field::

    compare.toml: solvers[1]: unknown key 'parms'; did you mean 'params'?
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mctp.errors import InputError, closest_hint
from mctp.support.input_files import load_toml

_TOP_KEYS = ("name", "seeds", "time_limit_s", "scenarios", "solvers")
_SCENARIO_KEYS = ("preset", "file", "seed", "objective", "label")
_SOLVER_KEYS = ("upper", "lower", "params", "label", "time_limit_s")
_OBJECTIVE_KEYS = ("q1", "q2", "q3", "q4")


def _require(ok: bool, message: str) -> None:
    """Raise :class:`InputError` with ``message`` unless ``ok``."""
    if not ok:
        raise InputError(message)


def _check_keys(table: Any, known: tuple[str, ...], where: str) -> dict:
    """Check that ``table`` is a table of ``known`` keys; return it."""
    _require(isinstance(table, dict), f"{where}: must be a table, got {table!r}")
    for key in table:
        _require(key in known, f"{where}: unknown key '{key}'" + closest_hint(key, known))
    return table


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _time_limit(value: Any, where: str) -> float | None:
    """A time limit in seconds (> 0) or ``None``."""
    if value is None:
        return None
    _require(_is_number(value) and math.isfinite(value) and value > 0,
             f"{where}: time_limit_s must be a number > 0, got {value!r}")
    return float(value)


@dataclass(frozen=True)
class ScenarioSpec:
    """A scenario of an experiment: a built-in preset or a scenario file.

    Parameters
    ----------
    preset
        Name of a built-in scenario (:func:`mctp.scenario.presets.scenario_preset`), or
        ``None`` for a file.
    seed
        Seed of the preset.
    file
        The scenario file as written in the config (relative to the config), or ``None``.
    path
        ``file`` resolved against the config's folder.
    objective
        Overrides of the scenario's objective weights, as sorted ``(name, value)`` pairs.
    label
        Display name (else the scenario's own name).
    """

    preset: str | None = None
    seed: int = 7
    file: str | None = None
    path: str | None = None
    objective: tuple[tuple[str, float], ...] = ()
    label: str | None = None

    @property
    def geometry_key(self) -> str:
        """What the city, stations, tasks and drone depend on (not the weights)."""
        if self.preset is not None:
            return f"preset:{self.preset}:seed={self.seed}"
        return f"file:{Path(self.file).as_posix()}"

    @property
    def key(self) -> str:
        """A stable key of this scenario: its source and the objective overrides."""
        overrides = "".join(f":{k}={v!r}" for k, v in self.objective)
        return self.geometry_key + overrides


@dataclass(frozen=True)
class SolverSpec:
    """A solver pair of an experiment.

    Parameters
    ----------
    upper, lower
        Backend names (``lower`` may be ``"none"``: no deconfliction).
    params
        Backend parameters as sorted ``(name, value)`` pairs.
    label
        Display name (else ``upper/lower``).
    time_limit_s
        Overrides the experiment's time limit for this pair.
    """

    upper: str
    lower: str = "none"
    params: tuple[tuple[str, Any], ...] = ()
    label: str | None = None
    time_limit_s: float | None = None

    @property
    def params_dict(self) -> dict:
        """The parameters as a dict."""
        return dict(self.params)

    @property
    def name(self) -> str:
        """The label, or ``upper/lower``."""
        return self.label or f"{self.upper}/{self.lower}"


@dataclass(frozen=True)
class RunSpec:
    """One run: a scenario, a solver pair, a seed and a time limit."""

    experiment: str
    scenario: ScenarioSpec
    solver: SolverSpec
    seed: int
    time_limit_s: float | None

    @property
    def run_id(self) -> str:
        """A short stable hash of what decides the run's result.

        The scenario key, the backends, their parameters, the seed and the time limit;
        labels and the experiment's name do not count.
        """
        doc = [self.scenario.key, self.solver.upper, self.solver.lower,
               self.solver.params_dict, self.seed, self.time_limit_s]
        text = json.dumps(doc, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(text.encode("utf-8")).hexdigest()[:12]

    def describe(self) -> str:
        """A short human description, e.g. ``case2 deap/highs seed 1``."""
        scenario = self.scenario.label or self.scenario.geometry_key.split(":", 1)[1]
        return f"{scenario} {self.solver.name} seed {self.seed}"


@dataclass(frozen=True)
class ExperimentConfig:
    """A parsed experiment config; :meth:`runs` lists its runs."""

    name: str
    seeds: tuple[int, ...]
    scenarios: tuple[ScenarioSpec, ...]
    solvers: tuple[SolverSpec, ...]
    time_limit_s: float | None = None
    source: str = "<config>"

    def runs(self) -> list[RunSpec]:
        """Every scenario x solver x seed, scenario-major (runs sharing geometry adjacent)."""
        return [RunSpec(self.name, scenario, solver, seed,
                        solver.time_limit_s if solver.time_limit_s is not None
                        else self.time_limit_s)
                for scenario in self.scenarios for solver in self.solvers
                for seed in self.seeds]


# ------------------------------------------------------------------------ reading


def _read_scenario(table: Any, where: str, folder: Path) -> ScenarioSpec:
    _check_keys(table, _SCENARIO_KEYS, where)
    has_preset, has_file = "preset" in table, "file" in table
    _require(has_preset != has_file, f"{where}: give exactly one of 'preset' or 'file'")
    label = table.get("label")
    _require(label is None or (isinstance(label, str) and label),
             f"{where}: label must be a non-empty string, got {label!r}")
    objective = _check_keys(table.get("objective", {}), _OBJECTIVE_KEYS, f"{where}: objective")
    for key, value in objective.items():
        _require(_is_number(value) and math.isfinite(value) and value >= 0,
                 f"{where}: objective: {key} must be a number >= 0, got {value!r}")
    overrides = tuple(sorted((k, float(v)) for k, v in objective.items()))
    if has_preset:
        from mctp.scenario.presets import SCENARIO_PRESETS

        preset = table["preset"]
        _require(isinstance(preset, str), f"{where}: preset must be a string, got {preset!r}")
        _require(preset in SCENARIO_PRESETS,
                 f"{where}: unknown preset '{preset}'; choose from: "
                 f"{', '.join(SCENARIO_PRESETS)}" + closest_hint(preset, SCENARIO_PRESETS))
        seed = table.get("seed", 7)
        _require(isinstance(seed, int) and not isinstance(seed, bool),
                 f"{where}: seed must be an integer, got {seed!r}")
        return ScenarioSpec(preset=preset, seed=seed, objective=overrides, label=label)
    _require("seed" not in table, f"{where}: seed applies to a preset only, not to a file")
    file = table["file"]
    _require(isinstance(file, str) and file, f"{where}: file must be a path, got {file!r}")
    path = folder / file
    _require(path.is_file(), f"{where}: file: no such file '{file}' (looked for {path})")
    return ScenarioSpec(file=file, path=str(path.resolve()), objective=overrides, label=label)


def _read_solver(table: Any, where: str, check_backends: bool) -> SolverSpec:
    _check_keys(table, _SOLVER_KEYS, where)
    _require("upper" in table, f"{where}: missing required field 'upper'")
    names = {}
    for level in ("upper", "lower"):
        value = table.get(level, "none" if level == "lower" else None)
        _require(isinstance(value, str), f"{where}: {level} must be a string, got {value!r}")
        names[level] = value
    if check_backends:
        check_solver_names(names["upper"], names["lower"], where)
    params = table.get("params", {})
    _require(isinstance(params, dict), f"{where}: params must be a table, got {params!r}")
    label = table.get("label")
    _require(label is None or (isinstance(label, str) and label),
             f"{where}: label must be a non-empty string, got {label!r}")
    return SolverSpec(names["upper"], names["lower"], tuple(sorted(params.items())), label,
                      _time_limit(table.get("time_limit_s"), where))


def check_solver_names(upper: str, lower: str, where: str) -> None:
    """Check both names against the solver registry as it is now.

    Raises
    ------
    InputError
        ``where: upper: unknown upper solver 'x'; choose from: ...``.
    """
    from mctp.solvers.registry import get_lower, get_upper

    for level, name, get in (("upper", upper, get_upper), ("lower", lower, get_lower)):
        if level == "lower" and name == "none":
            continue
        try:
            get(name)
        except InputError as exc:
            raise InputError(f"{where}: {level}: {exc}") from None


def check_available(config: ExperimentConfig) -> None:
    """Check that every backend of ``config`` can run here (its libraries import).

    Raises
    ------
    InputError
        Naming the solver entry and the fix.
    """
    from mctp.solvers.registry import get_lower, get_upper

    for k, solver in enumerate(config.solvers):
        where = f"{config.source}: solvers[{k}]"
        check_solver_names(solver.upper, solver.lower, where)
        backends = [get_upper(solver.upper)]
        if solver.lower != "none":
            backends.append(get_lower(solver.lower))
        for backend in backends:
            status = backend.available()
            _require(bool(status), f"{where}: {backend.level} solver '{backend.name}' is "
                                   f"unavailable: {status.reason}")


def _array(doc: dict, key: str, where: str) -> list:
    items = doc.get(key)
    _require(items is not None, f"{where}: missing required field '{key}' ([[{key}]] tables)")
    _require(isinstance(items, list) and len(items) > 0,
             f"{where}: {key} must be a non-empty array of tables ([[{key}]])")
    return items


def _unique(items: list, key, what: str, where: str) -> None:
    seen: dict = {}
    for k, item in enumerate(items):
        value = key(item)
        _require(value not in seen,
                 f"{where}: {what}[{k}] is the same as {what}[{seen.get(value)}]")
        seen[value] = k


def load_config(path: str | Path, check_backends: bool = True) -> ExperimentConfig:
    """Read an experiment config from TOML.

    Parameters
    ----------
    path
        The config file; scenario files in it are relative to its folder.
    check_backends
        Check the solver names against the registry (as it is when called).

    Raises
    ------
    InputError
        One line naming the file and the field for any bad value; unknown keys get the
        closest known one suggested.
    """
    path = Path(path)
    where = path.name
    doc = load_toml(path)
    _check_keys(doc, _TOP_KEYS, where)
    name = doc.get("name", path.stem)
    _require(isinstance(name, str) and name, f"{where}: name must be a non-empty string, "
                                             f"got {name!r}")
    seeds = doc.get("seeds", [0])
    _require(isinstance(seeds, list) and seeds
             and all(isinstance(s, int) and not isinstance(s, bool) for s in seeds),
             f"{where}: seeds must be a non-empty list of integers, got {seeds!r}")
    _require(len(set(seeds)) == len(seeds), f"{where}: seeds has a duplicate: {seeds}")
    scenarios = [_read_scenario(t, f"{where}: scenarios[{k}]", path.parent)
                 for k, t in enumerate(_array(doc, "scenarios", where))]
    solvers = [_read_solver(t, f"{where}: solvers[{k}]", check_backends)
               for k, t in enumerate(_array(doc, "solvers", where))]
    _unique(scenarios, lambda s: s.key, "scenarios", where)
    _unique(solvers, lambda s: (s.upper, s.lower, json.dumps(s.params_dict, sort_keys=True),
                                s.time_limit_s), "solvers", where)
    return ExperimentConfig(name=name, seeds=tuple(seeds), scenarios=tuple(scenarios),
                            solvers=tuple(solvers),
                            time_limit_s=_time_limit(doc.get("time_limit_s"), where),
                            source=where)


def with_objective(scenario, spec: ScenarioSpec):
    """``scenario`` with the objective overrides of ``spec`` applied."""
    if not spec.objective:
        return scenario
    try:
        weights = dataclasses.replace(scenario.objective, **dict(spec.objective))
    except InputError as exc:
        raise InputError(f"{spec.key}: objective: {exc}") from None
    return dataclasses.replace(scenario, objective=weights)
