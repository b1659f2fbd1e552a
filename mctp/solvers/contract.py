"""The backend contract: what a backend module provides, and its typed, frozen config.

An **upper** backend is a function

    solve(problem: AllocationProblem, config: Config, *, seed: int,
          stop: StoppingCriterion, progress: bool[, hold_oracle]) -> Result

(:class:`UpperSolve`), a **lower** backend a function

    solve_one(problem: HoldingProblem, config: Config, *, seed: int,
              stop: StoppingCriterion) -> Result

that solves one whole holding problem (:class:`LowerSolveOne`); the registry wraps it in
:func:`~mctp.solvers.lower.by_parts.solve_by_parts`. ``Config`` is the backend's frozen
dataclass of parameters with typed defaults: ``--param KEY=VALUE`` and an experiment's
``params`` are read into it by :func:`parse_config` (unknown keys get the closest known
one; values are checked against the field's type; ``__post_init__`` checks ranges).
Both return the one :class:`~mctp.solvers.results.Result`. Adding a backend: one module
with its config class and function, and one :class:`~mctp.solvers.registry.Backend`
entry.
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
