"""mctp: multi-UAV cooperative trajectory planning in cities.

The public API, imported on first use so that ``import mctp`` stays light::

    from mctp import load_scenario, solve, validate
"""

from __future__ import annotations

import importlib

__version__ = "0.1.0"

_EXPORTS = {
    "Scenario": "mctp.scenario.definition", "load_scenario": "mctp.scenario.definition",
    "save_scenario": "mctp.scenario.definition", "scenario_preset": "mctp.scenario.presets",
    "City": "mctp.geometry.city.buildings",
    "ControlNetwork": "mctp.geometry.network.control_network",
    "network_for": "mctp.pipeline.geometry", "flight_data_for": "mctp.pipeline.geometry",
    "FlightData": "mctp.geometry.legs.flight_data", "Site": "mctp.geometry.legs.site",
    "AllocationProblem": "mctp.models.upper", "evaluate": "mctp.models.upper",
    "HoldingProblem": "mctp.models.lower", "Schedule": "mctp.plans.schedule",
    "load_schedule": "mctp.plans.plan_file", "read_plan_file": "mctp.plans.plan_file",
    "Result": "mctp.solvers.results", "SolverError": "mctp.errors",
    "solve": "mctp.pipeline.bilevel", "validate": "mctp.plans.validate",
    "InputError": "mctp.errors",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(importlib.import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'mctp' has no attribute '{name}'")
