"""Planning methods: what the planner process asks for a plan at each planning instant.

A method turns (sim time, vessel state, what is known of the world) into a ``PlanOutcome``: an OCP result
plus the events that explain it (``no_path``, ``waypoint_switch``, ...). Every method reuses the one OCP
builder (``planner.ocp.DockingOCP``) and differs only in the pieces it plugs in: the spatial constraint,
the goal and the initial guess. Methods know nothing of Zenoh; ``planner.process`` does the talking, so a
method is testable in a plain loop and a benchmark can run them side by side.

| method   | spatial constraint                                      | goal                 | guess                  |
|----------|---------------------------------------------------------|----------------------|------------------------|
| direct   | the largest obstacle-free convex part of the (convex)    | the dock             | line, then shifted plan|
|          | harbor that holds the start (Martinsen et al. 2019)       |                      |                        |
| A        | the decomposition region of the active waypoint (3.2.33) | the active waypoint  | shifted plan / line    |
| B        | largest convex land-free set + obstacle ellipses (3.2.34)| the dock             | road-map line, shifted |
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import PlannerConfigError
from .models import PlanningModel
from .ocp import DockingOCP, OCPResult, OCPSettings, hold_plan, shift

__all__ = ["World", "Obstacle", "PlanOutcome", "PlanningMethod", "DirectMethod", "make_method", "METHOD_NAMES"]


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


@dataclass
class PlanOutcome:
    result: OCPResult
    """The plan (or a hold plan; see ``result.status``)."""
    goal: np.ndarray
    """The goal this solve aimed at (a waypoint for method A, the dock otherwise)."""
    events: list[tuple[str, str, dict]] = field(default_factory=list)
    """(kind, message, data) to publish, e.g. ("no_path", "...", {})."""
    info: dict[str, Any] = field(default_factory=dict)
    """Method specifics for the plan's stats (waypoint index, region, ...)."""


class PlanningMethod(ABC):
    """One planning method bound to one vessel model and OCP settings."""

    name: str = ""

    def __init__(self, model: PlanningModel, settings: OCPSettings):
        self.model = model
        self.settings = settings
        self.previous: OCPResult | None = None
        """The last successful plan (warm start)."""

    @abstractmethod
    def plan(self, t: float, x0: np.ndarray, world: World) -> PlanOutcome:
        """Plan from state ``x0`` (the model's state vector) at sim time ``t``. Never raises for a blocked or
        infeasible situation: return a hold plan with an explaining event instead."""

    def summary(self) -> dict[str, Any]:
        """Method-specific counters for the run summary."""
        return {}

    def record(self, recorder, t: float, world: World) -> None:
        """Log method-specific geometry to the run's recording (static where it does not change)."""

    def _warm_start(self, t: float):
        if self.previous is None or not self.previous.success:
            return None
        dt = t - float(self.previous.t[0])
        if dt <= 0 or dt >= float(self.previous.t[-1] - self.previous.t[0]):
            return None
        return shift(self.previous, dt)

    def hold(self, t: float, x0: np.ndarray, status: str) -> OCPResult:
        return hold_plan(x0, self.settings.horizon_s, self.settings.intervals, self.model, t0=t, status=status)


def obstacle_free_convex_set(harbor: np.ndarray, obstacles, point) -> np.ndarray:
    """A convex part of the convex ``harbor`` that holds ``point`` and no obstacle: each convex obstacle is
    cut away by the half-plane beyond one of its edges that keeps ``point``, the edge leaving the most area
    (nearest obstacles first). This is the single obstacle-free convex set of Martinsen et al. (2019)."""
    from .geometry import as_vertices, clip_convex, halfspaces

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
        from .geometry import is_convex

        if not is_convex(harbor):
            raise PlannerConfigError("method 'direct' needs a convex harbor polygon; use method A or B")
        super().__init__(model, settings)
        self.ocp = DockingOCP(model, settings)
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

        if self.region is not None:
            ring = np.vstack([self.region, self.region[:1]])
            recorder.log("world/direct/region", rr.LineStrips2D([ring], colors=[[90, 200, 90]]))


METHOD_NAMES = ("direct", "A", "B")


def ocp_settings(planner_cfg, n_halfspaces: int) -> OCPSettings:
    """OCP settings from a scenario's [planner] section; half-space rows sized to what the method uses
    (padding rows cost as much as real ones)."""
    return OCPSettings(horizon_s=planner_cfg.horizon_s, intervals=planner_cfg.intervals, degree=planner_cfg.degree,
                       solver=planner_cfg.solver, max_halfspaces=max(3, int(n_halfspaces)),
                       margin_m=planner_cfg.margin_m, max_iter=planner_cfg.max_iterations,
                       max_cpu_time_s=planner_cfg.max_solve_time_s, slack_max=math.inf if planner_cfg.max_slack_m is None else planner_cfg.max_slack_m,
                       spatial_at_collocation=planner_cfg.constrain_collocation_points)


def make_method(scenario, model: PlanningModel) -> PlanningMethod:
    """The method a scenario asks for."""
    name = scenario.planner.method
    harbor = np.asarray(scenario.harbor.polygon, dtype=float)
    if name == "direct":
        # each obstacle cut adds at most one edge to the convex set
        n_edges = len(harbor) + sum(1 for o in scenario.obstacles if o.kind == "known")
        return DirectMethod(model, ocp_settings(scenario.planner, n_edges), harbor)
    if name == "A":
        from .switched import MethodA

        return MethodA.from_scenario(scenario, model)
    if name == "B":
        from .warmstart import MethodB

        return MethodB.from_scenario(scenario, model)
    raise PlannerConfigError(f"planner.method {name!r} is not available; available: {', '.join(METHOD_NAMES)}")


def state_vector(model: PlanningModel, eta, nu, extras: dict[str, float]) -> np.ndarray:
    """The model's state vector from a vessel state message (actuator states from the plant's extras)."""
    x = list(eta) + list(nu)
    for name in model.state_names[6:]:
        key = f"{name}_actual"
        if key not in extras:
            raise PlannerConfigError(f"the plant reports no {key!r}, which the {type(model).__name__} needs")
        x.append(extras[key])
    return np.asarray(x, dtype=float)


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
