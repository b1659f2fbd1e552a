"""The two levels as the pipeline runs them: their backends, loaded, and when they stop."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from mctp.solvers.registry import get_lower, get_upper


@dataclass(frozen=True)
class Upper:
    """The upper level's backend, loaded, and how it runs.

    Parameters
    ----------
    name
        Backend name (``mctp solvers`` lists them).
    run
        The backend's ``solve`` (:meth:`mctp.solvers.registry.Backend.solve`).
    holds_in_search
        Whether the backend ranks its plans with their holds (the hold loop).
    params
        Backend parameters (for ``deap``: population, generations, hold_elite, ...).
    progress
        Show its progress bar.
    """

    name: str
    run: Callable = field(repr=False)
    holds_in_search: bool = False
    params: dict | None = None
    progress: bool = False

    @classmethod
    def named(cls, name: str, params: dict | None = None, progress: bool = False) -> Upper:
        """The registry's backend ``name``, loaded."""
        backend = get_upper(name)
        return cls(name, backend.load(), backend.holds_in_search, params, progress)


@dataclass(frozen=True)
class Lower:
    """The lower level: the backend of the final solve and the one in the upper search.

    Parameters
    ----------
    name
        The final solve's backend name (``"none"``: no lower level at all).
    run
        Its ``solve``, ``None`` for ``"none"``.
    loop_name
        The backend inside the upper search (``"none"``: no holds in the search).
    loop
        Its ``solve``, ``None`` for ``"none"``.
    """

    name: str
    run: Callable | None = field(default=None, repr=False)
    loop_name: str = "none"
    loop: Callable | None = field(default=None, repr=False)

    @classmethod
    def named(cls, name: str, loop_name: str | None = None) -> Lower:
        """The registry's backends, loaded; ``loop_name`` defaults to ``name`` and is
        ``"none"`` when ``name`` is."""
        run = None if name == "none" else get_lower(name).load()
        loop_name = name if loop_name is None else loop_name
        if run is None:
            loop_name = "none"
        loop = None if loop_name == "none" else get_lower(loop_name).load()
        return cls(name, run, loop_name, loop)


@dataclass(frozen=True)
class Stop:
    """When the levels stop.

    Parameters
    ----------
    time_limit_s
        Wall-clock limit of the upper level's search (``None``: its own criteria).
    lower_time_limit_s
        Limit of the final lower solve (default: ``time_limit_s``, else the lower
        backend's registry default).
    """

    time_limit_s: float | None = None
    lower_time_limit_s: float | None = None

    @property
    def final_lower_s(self) -> float | None:
        """The final lower solve's limit."""
        return self.lower_time_limit_s or self.time_limit_s
