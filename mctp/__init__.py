"""mctp: multi-UAV cooperative trajectory planning in cities.

The public API, imported on first use so that ``import mctp`` stays light::

    from mctp import load_scenario, solve, validate
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "Scenario": "mctp.scenario", "load_scenario": "mctp.scenario",
    "save_scenario": "mctp.scenario", "scenario_preset": "mctp.scenario_presets",
    "City": "mctp.geometry.city", "ControlNetwork": "mctp.geometry.network",
    "network_for": "mctp.geometry.network", "FlightData": "mctp.geometry.flight_data",
    "AllocationProblem": "mctp.models.upper", "evaluate": "mctp.models.upper",
    "HoldingProblem": "mctp.models.lower", "Schedule": "mctp.models.schedule",
    "load_schedule": "mctp.models.plan_file", "read_plan_file": "mctp.models.plan_file",
    "Result": "mctp.solvers.results", "SolverError": "mctp.errors", "solve": "mctp.bilevel",
    "validate": "mctp.validate", "InputError": "mctp.errors",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'mctp' has no attribute '{name}'")
