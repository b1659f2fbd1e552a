"""The backend contract: what a backend module provides, and its typed, frozen config.

A backend is **one module and one registry line**. The module holds:

* a config: a frozen dataclass whose fields are its ``--param KEY=VALUE`` parameters, each
  with a typed default (``int``, ``float``, ``str``, ``bool``, optionally ``| None``); its
  ``__post_init__`` raises :class:`~mctp.errors.InputError` on a value out of range. No
  parameters: an empty dataclass. :func:`parse_config` reads ``--param`` and an
  experiment's ``params`` into it (unknown keys get the closest known one);
* its function, which returns the one :class:`~mctp.solvers.results.Result`, made by
  :func:`~mctp.solvers.results.upper_result` or :func:`~mctp.solvers.results.lower_result`,
  with a termination from :data:`~mctp.solvers.results.TERMINATIONS`.

An **upper** backend (``mctp/solvers/upper/``) provides :class:`UpperSolve`::

    solve(problem: AllocationProblem, config, *, seed: int, stop: StoppingCriterion,
          progress: bool = False) -> Result

with the plan and its :func:`~mctp.models.upper.evaluate` verdict; it reads its time
limit from ``stop.time_limit_s`` (``None``: none) or calls ``stop(best)`` once per
iteration. With ``holds_in_search=True`` in its registry line it also takes a
``hold_oracle`` keyword (the lower level inside its fitness).

A **lower** backend (``mctp/solvers/lower/``) provides :class:`LowerSolveOne`::

    solve_one(problem: HoldingProblem, config, *, seed: int, stop: StoppingCriterion
              [, incumbent=None]) -> Result

which solves one whole holding problem, with the holds in seconds, their
``problem.objective`` and whether :func:`~mctp.models.lower.check_holds` accepts them; it
honours ``stop.time_limit_s`` and, where its solver has a deterministic budget,
``stop.work_limit``. The registry wraps it in
:func:`~mctp.solvers.lower.by_parts.solve_by_parts` (independent parts, row generation),
which passes ``incumbent`` (feasible holds known so far) to a function that takes it.

The registry line is one :class:`~mctp.solvers.registry.Backend` entry in
``UPPER_BACKENDS`` or ``LOWER_BACKENDS`` of :mod:`mctp.solvers.registry`: name, level,
module, one-line description, the libraries it needs and how to install them, the
function and config names, its default time limit and (lower) ``exact=False`` when it
proves no optimum, e.g.::

    Backend("mine", "lower", "mctp.solvers.lower.mine", "what it is", ("somelib",),
            "pip install somelib", "solve_one", "MineConfig", exact=False),

``mctp solvers``, the command line's choices, experiment configs and the backend test
matrix read that table. The dummy backends of ``tests/solvers/test_contract.py`` are a
worked example.
"""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, Protocol

from mctp.errors import InputError, closest_hint
from mctp.solvers.results import Result
from mctp.solvers.stop import StoppingCriterion


class UpperSolve(Protocol):
    """An upper backend's ``solve``."""

    def __call__(self, problem: Any, config: Any, *, seed: int, stop: StoppingCriterion,
                 progress: bool = False) -> Result: ...


class LowerSolveOne(Protocol):
    """A lower backend's one-model solve of a whole holding problem."""

    def __call__(self, problem: Any, config: Any, *, seed: int,
                 stop: StoppingCriterion) -> Result: ...


_TYPE_WORDS = {int: "an integer", float: "a number", str: "a string", bool: "true or false"}


def _accepts(kind: type, value: Any) -> tuple[bool, Any]:
    """Whether ``value`` fits ``kind`` (an integral float fits int), and the value as it."""
    if kind is bool:
        return isinstance(value, bool), value
    if isinstance(value, bool):
        return False, value
    if kind is int:
        if isinstance(value, int):
            return True, value
        if isinstance(value, float) and value.is_integer():
            return True, int(value)
        return False, value
    if kind is float:
        return isinstance(value, int | float), float(value) if isinstance(
            value, int | float) else value
    return isinstance(value, kind), value


def config_fields(cls: type) -> dict[str, tuple[tuple[type, ...], Any]]:
    """``name -> (accepted types, default)`` of a config dataclass (``None`` in the types
    when the field is optional)."""
    hints = typing.get_type_hints(cls)
    out = {}
    for f in dataclasses.fields(cls):
        hint = hints[f.name]
        args = typing.get_args(hint) if isinstance(hint, types.UnionType) or \
            typing.get_origin(hint) is typing.Union else (hint,)
        out[f.name] = (tuple(type(None) if a is type(None) else a for a in args), f.default)
    return out


def parse_config(cls: type, params: dict | Any | None, solver: str) -> Any:
    """``params`` (a dict, or already a ``cls``) as a ``cls`` instance, checked.

    Raises
    ------
    InputError
        ``solver: unknown parameter 'x'; did you mean 'y'?; known: ...``, or ``solver:
        parameter 'x' must be an integer, got 'abc'``, or the config's own range check.
    """
    if isinstance(params, cls):
        return params
    params = dict(params or {})
    fields = config_fields(cls)
    kwargs = {}
    for key, value in params.items():
        if key not in fields:
            raise InputError(f"{solver}: unknown parameter '{key}'" + closest_hint(key, fields)
                             + (f"; known: {', '.join(fields)}" if fields else
                                "; it takes none"))
        kinds, _ = fields[key]
        if value is None and type(None) in kinds:
            kwargs[key] = None
            continue
        for kind in kinds:
            ok, cast = _accepts(kind, value) if kind is not type(None) else (False, value)
            if ok:
                kwargs[key] = cast
                break
        else:
            words = " or ".join(_TYPE_WORDS.get(k, "null" if k is type(None) else k.__name__)
                                for k in kinds)
            raise InputError(f"{solver}: parameter '{key}' must be {words}, got {value!r}")
    return cls(**kwargs)
