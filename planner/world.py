"""What the planner knows of the world: the harbor, the dock and the obstacles (``World``, ``Obstacle``), and the
vessel state in a planning model's terms (``state_vector``). Built by ``planner.process`` from the messages;
read by every method and by ``planner.dynamic``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import PlannerConfigError
from .ocp.models import PlanningModel

__all__ = ["World", "Obstacle", "state_vector"]


@dataclass(frozen=True)
class Obstacle:
    """An obstacle as the planner knows it: polygon (world frame, m) at time ``t`` and velocity (m/s)."""

    id: int
    polygon: np.ndarray
    velocity: tuple[float, float] = (0.0, 0.0)
    t: float = 0.0
    kind: str = ""
    """What the sensor called it (known | hidden | moving); a moving obstacle stays moving when it stops."""

    @property
    def moving(self) -> bool:
        return self.kind == "moving" or bool(np.any(np.asarray(self.velocity, dtype=float) != 0.0))


@dataclass(frozen=True)
class World:
    """What the planner knows: the harbor, the dock and the obstacles seen so far."""

    harbor: np.ndarray
    """Harbor (water) polygon vertices (n, 2), m."""
    dock: np.ndarray
    """Dock pose (3,): x, y (m), psi (rad)."""
    obstacles: tuple[Obstacle, ...] = ()
    version: int = 0
    """Bumped whenever the map changes (a method may cache on it)."""


def state_vector(model: PlanningModel, eta, nu, extras: dict[str, float]) -> np.ndarray:
    """The model's state vector from a vessel state message (actuator states from the plant's extras)."""
    x = list(eta) + list(nu)
    for name in model.state_names[6:]:
        key = f"{name}_actual"
        if key not in extras:
            raise PlannerConfigError(f"the plant reports no {key!r}, which the {type(model).__name__} needs")
        x.append(extras[key])
    return np.asarray(x, dtype=float)
