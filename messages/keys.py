"""Zenoh key expressions of one run. Every key lives under ``berth/<run>/``.

| key                 | from -> to                  | payload                          |
|---------------------|-----------------------------|----------------------------------|
| ``scenario``        | orchestrator (queryable)    | RunInfo: run id, pace, scenario  |
| ``state``           | orchestrator -> all         | VesselState                      |
| ``command``         | controller -> orchestrator  | ThrusterCommand                  |
| ``estimate``        | controller -> planner, all  | VesselState, nu from the observer (eta-only plants) |
| ``plan``            | planner -> controller, all  | Plan                             |
| ``plan_ack``        | planner -> controller       | PlanAck (plan kept at an instant)|
| ``obstacles``       | sensor -> planner           | Obstacles                        |
| ``event``           | anyone -> all               | Event                            |
| ``plant/step``      | orchestrator -> plant       | PlantStep (inputs, advance)      |
| ``plant/sample``    | plant -> orchestrator       | PlantSample (outputs at a step)  |
| ``rrd/<role>``      | participant -> orchestrator | RecordingSegment (Rerun bytes)   |
| ``alive/<role>``    | liveliness token            | presence; its loss is a failure  |
| ``info/<role>``     | participant (queryable)     | ParticipantInfo                  |
"""
from __future__ import annotations

import re
from dataclasses import dataclass

__all__ = ["RunKeys", "validate_run_id"]

_RUN_ID = re.compile(r"^[A-Za-z0-9_.-]{1,64}$")


def validate_run_id(run: str) -> str:
    """Return ``run`` if it is usable inside a key expression, else raise ValueError saying what is allowed."""
    if not _RUN_ID.match(run):
        raise ValueError(
            f"run id {run!r} is not usable as a Zenoh key chunk: use 1-64 characters from A-Z a-z 0-9 _ . -"
        )
    return run


@dataclass(frozen=True)
class RunKeys:
    """The key expressions of run ``run``."""

    run: str

    def __post_init__(self) -> None:
        validate_run_id(self.run)

    @property
    def prefix(self) -> str:
        return f"berth/{self.run}"

    @property
    def scenario(self) -> str:
        return f"{self.prefix}/scenario"

    @property
    def state(self) -> str:
        return f"{self.prefix}/state"

    @property
    def command(self) -> str:
        return f"{self.prefix}/command"

    @property
    def estimate(self) -> str:
        return f"{self.prefix}/estimate"

    @property
    def plan(self) -> str:
        return f"{self.prefix}/plan"

    @property
    def plan_ack(self) -> str:
        return f"{self.prefix}/plan_ack"

    @property
    def obstacles(self) -> str:
        return f"{self.prefix}/obstacles"

    @property
    def plant_step(self) -> str:
        return f"{self.prefix}/plant/step"

    @property
    def plant_sample(self) -> str:
        return f"{self.prefix}/plant/sample"

    @property
    def event(self) -> str:
        return f"{self.prefix}/event"

    def rrd(self, role: str = "*") -> str:
        return f"{self.prefix}/rrd/{role}"

    def alive(self, role: str = "*") -> str:
        return f"{self.prefix}/alive/{role}"

    def info(self, role: str = "*") -> str:
        return f"{self.prefix}/info/{role}"

    @staticmethod
    def last_chunk(key: str) -> str:
        """The role at the end of ``.../alive/<role>`` or ``.../rrd/<role>``."""
        return str(key).rsplit("/", 1)[-1]
