"""Exceptions of the plant layer."""
from __future__ import annotations

__all__ = ["PlantError", "PlantConfigError"]


class PlantError(RuntimeError):
    """An FMI call failed or the plant produced a non-finite output while running."""

    exit_reason = "plant_error"


class PlantConfigError(PlantError, ValueError):
    """The plant cannot be used as configured: unreadable FMU, unsupported FMI kind, a bad port map, a unit of
    the wrong dimension, a start that does not match the scenario. Raised before anything runs (exit 2)."""

    exit_reason = "bad_fmu"
