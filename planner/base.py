"""What every planning method shares: the ``PlanningMethod`` base, the ``PlanOutcome`` it returns, ``ocp_settings``.

A method turns (sim time, vessel state, what is known of the world) into a ``PlanOutcome``: an OCP result
plus the events that explain it (``no_path``, ``waypoint_switch``, ...). Every method reuses the one OCP
builder (``planner.ocp.problem.DockingOCP``) and differs only in the pieces it plugs in: the spatial constraint,
the goal and the initial guess. Methods know nothing of Zenoh; ``planner.process`` does the talking, so a
method is testable in a plain loop and a benchmark can run them side by side. The methods themselves are
listed in ``planner.registry``.
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from messages.scenario import solver_for

from .ocp.models import PlanningModel
from .ocp.problem import OCPResult, OCPSettings, hold_plan, shift
from .world import World

__all__ = ["PlanOutcome", "PlanningMethod", "ocp_settings"]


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


def ocp_settings(planner_cfg, n_halfspaces: int, *, vessel: str = "") -> OCPSettings:
    """OCP settings from a scenario's [planner] section; half-space rows sized to what the method uses
    (padding rows cost as much as real ones). ``vessel`` (the scenario's ``vessel.model``) and the scenario's
    method resolve ``planner.solver = "auto"`` (``messages.scenario.solver_for``: the hybrid's A and B as the
    hybrid)."""
    return OCPSettings(horizon_s=planner_cfg.horizon_s, intervals=planner_cfg.intervals, degree=planner_cfg.degree,
                       solver=solver_for(planner_cfg, vessel), warm_start=warm_start(planner_cfg),
                       fallback=planner_cfg.fallback_solver, max_halfspaces=max(3, int(n_halfspaces)),
                       margin_m=planner_cfg.margin_m, max_iter=planner_cfg.max_iterations,
                       max_cpu_time_s=planner_cfg.max_solve_time_s, slack_max=math.inf if planner_cfg.max_slack_m is None else planner_cfg.max_slack_m,
                       spatial_at_collocation=planner_cfg.constrain_collocation_points,
                       terminal_rest=terminal_rest(planner_cfg))


def warm_start(planner_cfg) -> str:
    """A scenario's ``planner.warm_start``, ``auto`` resolved: primal-dual for method direct (measured, issue 15,
    milliAmpere closed loop: IPOPT 17.5 -> 9.5 iterations a replan, CPU 184 -> 110 ms; its shipped scenarios dock
    as before, within 0.6 % of the time), primal for the others (A: no gain, B: none either, a first plan slower)."""
    if planner_cfg.warm_start == "auto":
        return "primal_dual" if planner_cfg.method == "direct" else "primal"
    return planner_cfg.warm_start


def terminal_rest(planner_cfg) -> bool:
    """Whether a scenario's plans end at rest (``planner.terminal``): rest, or auto with period_s >= horizon_s
    (each plan is then executed to its end, so its end state is where the next plan must start from)."""
    if planner_cfg.terminal == "auto":
        return planner_cfg.period_s >= planner_cfg.horizon_s
    return planner_cfg.terminal == "rest"


def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi
