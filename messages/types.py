"""The message types exchanged between Berth's processes.

Every message is a frozen dataclass with a wire ``TYPE`` name. All carry the step index ``step`` they belong
to and the sim time ``t`` (s). Vectors follow Fossen (2011): eta = [x, y, psi] (m, m, rad; NED, x north),
nu = [u, v, r] (m/s, m/s, rad/s; body frame), tau = [X, Y, N] (N, N, N m).

Field metadata ``shape`` gives the shape an array field must have (None = any length); see ``codec``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "SCHEMA_VERSION",
    "EVENT_KINDS",
    "VesselState",
    "ThrusterCommand",
    "Plan",
    "Event",
    "ParticipantInfo",
    "RunInfo",
    "ObstacleTrack",
    "Obstacles",
    "PlanAck",
    "PlantStep",
    "PlantSample",
    "MESSAGE_TYPES",
]

SCHEMA_VERSION = 1
"""Bumped on any incompatible change; decoders reject other versions."""

EVENT_KINDS = (
    "run_started",
    "run_end",
    "participant_joined",
    "participant_lost",
    "participant_stalled",
    "plant_error",
    "plant_lost",
    "bad_message",
    "solve_failed",
    "no_path",
    "replan",
    "waypoint_switch",
    "detection",
    "wait",
    "resume",
    "reached",
    "docked",
    "time_limit",
    "collision",
    "info",
)


def _arr(*shape):
    return field(metadata={"shape": shape})


@dataclass(frozen=True)
class VesselState:
    """The plant's state after step ``step - 1``, i.e. at t = step * h.

    On ``state`` (orchestrator) it is what the plant measures; on ``estimate`` (controller) it is the
    observer's estimate, with the same step and time."""

    TYPE = "state"
    step: int
    t: float
    eta: tuple[float, float, float]
    nu: tuple[float, float, float] | None
    """None when the plant outputs the pose only (vessel.outputs = "eta"): see ``estimate``."""
    extras: dict[str, float] = field(default_factory=dict)
    """Further plant outputs: feedback roles (e.g. actual azimuth angles alpha1_actual, rad) and outputs no
    role maps (by FMU variable name, in the FMU's units)."""


@dataclass(frozen=True)
class ThrusterCommand:
    """Thruster commands for step ``step``, by command role (the plant's input ports)."""

    TYPE = "command"
    step: int
    t: float
    values: dict[str, float]
    source: str = "dp"
    """What produced it: dp | open_loop | hold."""
    tau: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """The body-frame force the commands are meant to produce (N, N, N m)."""


@dataclass(frozen=True, eq=False)
class Plan:
    """A planned trajectory (planner -> controller). Arrays are on the plan's own time grid ``times``."""

    TYPE = "plan"
    step: int
    """The step whose state the plan was planned from."""
    t: float
    plan_id: int
    method: str
    status: str
    """Solver return status, or hold/no_path/failed for fallback plans."""
    success: bool
    times: np.ndarray = _arr(None)
    """Absolute sim times of the samples (s), shape (K,)."""
    eta: np.ndarray = _arr(None, 3)
    nu: np.ndarray = _arr(None, 3)
    tau: np.ndarray = _arr(None, 3)
    """Planned body forces on each interval, shape (K-1, 3)."""
    commands: np.ndarray = _arr(None, None)
    """Planned thruster commands on each interval, shape (K-1, len(command_names))."""
    command_names: tuple[str, ...] = ()
    eta0: tuple[float, float, float] = (0.0, 0.0, 0.0)
    nu0: tuple[float, float, float] = (0.0, 0.0, 0.0)
    goal: tuple[float, float, float] = (0.0, 0.0, 0.0)
    stats: dict[str, Any] = field(default_factory=dict)
    """Solve statistics: solve_time_s, iterations, linear_solver, solver, objective, ..."""

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Plan):
            return NotImplemented
        from dataclasses import fields

        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray):
                if a.shape != np.shape(b) or not np.array_equal(a, b):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None


@dataclass(frozen=True)
class Event:
    """Something that happened, for the record and for the other participants."""

    TYPE = "event"
    step: int
    t: float
    kind: str
    source: str
    """Role of the sender."""
    message: str = ""
    data: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class ParticipantInfo:
    """Who a participant is (served on ``info/<role>``)."""

    TYPE = "participant"
    step: int
    t: float
    role: str
    pid: int
    host: str
    version: str = ""


@dataclass(frozen=True)
class RunInfo:
    """The run a participant joins: served by the orchestrator on ``scenario``."""

    TYPE = "run"
    step: int
    t: float
    run: str
    pace: str
    """lockstep | realtime"""
    scenario: dict[str, Any]
    """The validated scenario as plain data (``messages.scenario.scenario_to_dict``)."""
    scenario_path: str = ""


@dataclass(frozen=True, eq=False)
class ObstacleTrack:
    """One detected obstacle: polygon (world frame, m) at time t of the message, and its velocity (m/s)."""

    TYPE = "obstacle"
    step: int
    t: float
    id: int
    polygon: np.ndarray = _arr(None, 2)
    velocity: tuple[float, float] = (0.0, 0.0)
    kind: str = "static"

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, ObstacleTrack)
            and (self.step, self.t, self.id, self.velocity, self.kind)
            == (other.step, other.t, other.id, other.velocity, other.kind)
            and np.array_equal(self.polygon, other.polygon)
        )

    __hash__ = None


@dataclass(frozen=True)
class Obstacles:
    """The obstacles a sensor sees at step ``step``."""

    TYPE = "obstacles"
    step: int
    t: float
    tracks: tuple[ObstacleTrack, ...] = ()


@dataclass(frozen=True)
class PlanAck:
    """The planner's answer at a sensor instant where it kept its plan (no new Plan): plan ``plan_id`` stays."""

    TYPE = "plan_ack"
    step: int
    t: float
    plan_id: int


@dataclass(frozen=True)
class PlantStep:
    """Orchestrator -> plant participant: set ``inputs`` (SI, by input role) and advance from ``t`` by ``h``
    (``advance = False``: only report the outputs at ``step``, e.g. step 0). Answered by one ``PlantSample``;
    a repeated request gets the same answer (idempotent, like states and commands)."""

    TYPE = "plant_step"
    step: int
    t: float
    h: float
    inputs: dict[str, float]
    advance: bool = True


@dataclass(frozen=True)
class PlantSample:
    """Plant participant -> orchestrator: the plant's outputs at ``step`` (t = step * h), in SI."""

    TYPE = "plant_sample"
    step: int
    t: float
    eta: tuple[float, float, float]
    nu: tuple[float, float, float] | None = None
    """The plant's body velocity, if it has one."""
    feedback: dict[str, float] = field(default_factory=dict)
    """Feedback roles (e.g. alpha1_actual, rad)."""
    extras: dict[str, float] = field(default_factory=dict)
    """Outputs no role maps, by variable name (FMU units)."""
    interface: dict[str, Any] = field(default_factory=dict)
    """The resolved interface (``PlantInterface.describe()``), in the first sample."""
    error: str = ""
    """Non-empty: the plant failed (FMU error, bad configuration); the message says why."""


MESSAGE_TYPES = {
    cls.TYPE: cls
    for cls in (VesselState, ThrusterCommand, Plan, Event, ParticipantInfo, RunInfo, ObstacleTrack, Obstacles,
                PlanAck, PlantStep, PlantSample)
}
