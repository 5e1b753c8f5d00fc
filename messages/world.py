"""The ground truth of a scenario's obstacles over sim time: one definition for the sensor that reveals
them, the referee that checks clearance and the recording that shows them."""
from __future__ import annotations

import numpy as np

from .scenario import ObstacleConfig

__all__ = ["obstacle_offset", "obstacle_polygon_at", "obstacle_velocity_at"]


def obstacle_offset(ob: ObstacleConfig, t: float) -> np.ndarray:
    """Translation (m) of the obstacle's polygon at sim time ``t`` from its polygon as written."""
    if ob.path:
        p = np.asarray(ob.path, dtype=float)
        return np.array([np.interp(t, p[:, 0], p[:, 1]), np.interp(t, p[:, 0], p[:, 2])])
    return np.asarray(ob.velocity, dtype=float) * float(t)


def obstacle_polygon_at(ob: ObstacleConfig, t: float) -> np.ndarray:
    """Vertices (n, 2) of the obstacle at sim time ``t``."""
    return np.asarray(ob.polygon, dtype=float) + obstacle_offset(ob, t)


def obstacle_velocity_at(ob: ObstacleConfig, t: float) -> tuple[float, float]:
    """Velocity (m/s) at sim time ``t`` (of the path segment holding t; zero outside the path)."""
    if ob.path:
        p = np.asarray(ob.path, dtype=float)
        i = int(np.searchsorted(p[:, 0], t, side="right")) - 1
        if i < 0 or i >= len(p) - 1:
            return (0.0, 0.0)
        dt = p[i + 1, 0] - p[i, 0]
        return (float((p[i + 1, 1] - p[i, 1]) / dt), float((p[i + 1, 2] - p[i, 2]) / dt))
    return (float(ob.velocity[0]), float(ob.velocity[1]))
