"""OCP pieces on the hull vertices plus points on the hull edges (``planner.geometry.ellipses.hull_points``).

``HullPointEllipseConstraint`` keeps those points outside the static obstacle ellipses of method B (eq.
3.2.34f), ``HullPointMovingEllipseConstraint`` outside the predicted moving ellipses of ``planner.dynamic``.
The extra points are affine combinations of the world hull vertices the OCP hands every spatial piece. They
live with the OCP (CasADi expressions over ``planner.ocp.problem``'s constraints), not with the geometry,
so that the geometry stays below the OCP and free of CasADi.
"""
from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

from ..errors import PlannerConfigError
from .problem import EllipseConstraint, MovingEllipseConstraint

__all__ = ["HullPointEllipseConstraint", "HullPointMovingEllipseConstraint"]


class HullPointEllipseConstraint(EllipseConstraint):
    """``EllipseConstraint`` (eq. 3.2.21/3.2.34f) on the hull vertices plus ``splits[i]`` points per hull edge.

    The OCP hands every spatial piece the world positions of the hull vertices; the extra points are affine
    combinations of them, so they ride on the rigid body exactly. Rows: points x ``max_count`` per stage.
    """

    def __init__(self, max_count: int, eps: float, splits: Sequence[int]):
        super().__init__(max_count, eps)
        self.splits = tuple(int(s) for s in splits)

    def expr(self, points: ca.SX, p: ca.SX, s: ca.SX) -> ca.SX:
        return super().expr(_split_edges(points, self.splits, type(self).__name__), p, s)

    def __repr__(self) -> str:
        return f"HullPointEllipseConstraint(max_count={self.max_count}, eps={self.eps}, splits={self.splits})"


class HullPointMovingEllipseConstraint(MovingEllipseConstraint):
    """``MovingEllipseConstraint`` (predicted moving obstacles) on the hull vertices plus ``splits[i]`` points per
    hull edge, as ``HullPointEllipseConstraint``."""

    def __init__(self, max_count: int, eps: float, splits: Sequence[int], intervals: int | None = None):
        super().__init__(max_count, eps, intervals)
        self.splits = tuple(int(s) for s in splits)

    def expr_at(self, points: ca.SX, p: ca.SX, s: ca.SX, node: float) -> ca.SX:
        return super().expr_at(_split_edges(points, self.splits, type(self).__name__), p, s, node)

    def __repr__(self) -> str:
        return (f"HullPointMovingEllipseConstraint(max_count={self.max_count}, eps={self.eps}, "
                f"splits={self.splits}, intervals={self.intervals})")


def _split_edges(points: ca.SX, splits: tuple[int, ...], who: str) -> ca.SX:
    """World hull vertices (2, n) -> the points of ``hull_points`` (2, p), as affine combinations."""
    n = points.shape[1]
    if n != len(splits):
        raise PlannerConfigError(f"{who} was made for a {len(splits)}-vertex hull, got {n} vertices")
    cols = []
    for i in range(n):
        a, b = points[:, i], points[:, (i + 1) % n]
        cols.append(a)
        m = splits[i]
        cols += [a + (j / (m + 1)) * (b - a) for j in range(1, m + 1)]
    return ca.horzcat(*cols)
