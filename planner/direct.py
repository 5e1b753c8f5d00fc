"""The direct method (the baseline): one OCP to the dock, the hull inside one obstacle-free convex part of the
(convex) harbor that holds the start (thesis 3.2.5, eq. 3.2.23; Martinsen et al. 2019).
"""
from __future__ import annotations

import numpy as np

from .base import PlanOutcome, PlanningMethod
from .errors import PlannerConfigError
from .geometry.polygons import as_vertices, clip_convex, halfspaces, is_convex
from .ocp.models import PlanningModel
from .ocp.problem import OCPSettings
from .ocp.rti import docking_ocp
from .world import World

__all__ = ["DirectMethod", "obstacle_free_convex_set"]


def obstacle_free_convex_set(harbor: np.ndarray, obstacles, point) -> np.ndarray:
    """A convex part of the convex ``harbor`` that holds ``point`` and no obstacle: each convex obstacle is
    cut away by the half-plane beyond one of its edges that keeps ``point``, the edge leaving the most area
    (nearest obstacles first). This is the single obstacle-free convex set of Martinsen et al. (2019)."""
    region = as_vertices(harbor)
    p = np.asarray(point, dtype=float)[:2]
    obs = sorted((as_vertices(o) for o in obstacles), key=lambda v: float(np.min(np.hypot(*(v - p).T))))
    for verts in obs:
        A, b = halfspaces(verts)
        best, best_area = None, -1.0
        for a_row, b_row in zip(A, b):
            if a_row @ p < b_row:  # point is not beyond this edge
                continue
            cut = clip_convex(region, -a_row[None, :], -np.array([b_row]))
            if len(cut) >= 3:
                x, y = cut[:, 0], cut[:, 1]
                area = 0.5 * abs(float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))
                if area > best_area:
                    best, best_area = cut, area
        if best is None:
            raise PlannerConfigError(f"the start {p.tolist()} lies inside an obstacle; no obstacle-free convex set holds it")
        region = best
    return region


class DirectMethod(PlanningMethod):
    """The baseline: one OCP to the dock with every hull vertex inside one obstacle-free convex set
    (thesis 3.2.5, eq. 3.2.23; Martinsen et al. 2019). With obstacles between the start and the dock the set
    cannot hold the dock, and the vessel stops at the set's edge nearest the dock: the local optimum that
    methods A and B are made to escape."""

    name = "direct"

    def __init__(self, model: PlanningModel, settings: OCPSettings, harbor: np.ndarray):
        if not is_convex(harbor):
            raise PlannerConfigError("method 'direct' needs a convex harbor polygon; use method A or B")
        super().__init__(model, settings)
        self.ocp = docking_ocp(model, settings)
        self.region: np.ndarray | None = None
        self._version = -1

    def plan(self, t: float, x0: np.ndarray, world: World) -> PlanOutcome:
        events = []
        if self.region is None or world.version != self._version:
            static = [o.polygon for o in world.obstacles if not o.moving]
            self.region = obstacle_free_convex_set(world.harbor, static, x0[:2])
            self._version = world.version
            if static:
                events.append(("info", f"direct: one convex set of {len(self.region)} edges keeps the hull clear of "
                               f"{len(static)} obstacle(s)", {}))
        res = self.ocp.solve(x0, world.dock, polygon=self.region, warm_start=self._warm_start(t), t0=t)
        if res.success:
            self.previous = res
        return PlanOutcome(res, np.asarray(world.dock, dtype=float), events)

    def record(self, recorder, t: float, world: World) -> None:
        import rerun as rr

        from messages.recording import COLORS

        if self.region is not None:
            ring = np.vstack([self.region, self.region[:1]])
            recorder.set_time(t)
            recorder.log("world/direct/region", rr.LineStrips2D([ring], colors=[COLORS["region"]]))
