"""Exceptions of the orchestrator."""
from __future__ import annotations

from plant.errors import PlantConfigError, PlantError

__all__ = ["CoSimError", "PlantError", "PlantConfigError", "PlantLost", "ParticipantError", "ParticipantLost",
           "ParticipantStalled", "StartupError", "PlantCrashedStarting"]


class CoSimError(RuntimeError):
    """The co-simulation cannot go on."""

    exit_reason = "cosim_error"


class ParticipantError(CoSimError):
    def __init__(self, role: str, message: str):
        super().__init__(message)
        self.role = role


class ParticipantLost(ParticipantError):
    """A participant's liveliness token disappeared (process died or its link broke)."""

    exit_reason = "participant_lost"


class ParticipantStalled(ParticipantError):
    """A participant did not answer a step within its timeout."""

    exit_reason = "participant_stalled"


class StartupError(CoSimError):
    """A participant did not appear, or exited, before the run started."""

    exit_reason = "startup_failed"


class PlantCrashedStarting(StartupError):
    """The plant participant's process died before it joined: it opens its FMU as it starts, so the FMU
    crashed while it was loaded (``RemotePlant.died_loading`` says so, exit 2)."""


class PlantLost(PlantError):
    """The plant participant crashed, vanished or did not answer a step within run.step_timeout_s."""

    exit_reason = "plant_lost"

    def __init__(self, role: str, message: str):
        super().__init__(message)
        self.role = role
