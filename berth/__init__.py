"""Berth: co-simulation of autonomous docking for surface vessels.

The Python API is ``berth.api`` (``berth.run``, ``berth.load_scenario``, ``berth.Plant``, ...); its names are
importable from ``berth`` itself and load on first use, so ``import berth`` stays cheap (the pytest plugin
and the command line import it).
"""
from __future__ import annotations

_API = ("load_scenario", "override", "resolve", "run", "Plant", "RunResult", "RunEvent", "Trajectory",
        "ScenarioError", "PlantConfigError", "RunSetupError", "shipped_scenarios", "EXIT_REACHED",
        "EXIT_NOT_REACHED", "EXIT_BAD_INPUT", "EXIT_FAILURE")

__all__ = list(_API)


def __getattr__(name: str):
    if name in _API:
        from . import api

        return getattr(api, name)
    raise AttributeError(f"module 'berth' has no attribute {name!r}")
