"""The planning methods there are, and the one a scenario asks for (``make_method``).

Every method plugs its pieces into the one OCP builder (``planner.ocp.problem.DockingOCP``; the shared parts are
in ``planner.base``):

| method   | spatial constraint                                      | goal                 | guess                  |
|----------|---------------------------------------------------------|----------------------|------------------------|
| direct   | the largest obstacle-free convex part of the (convex)    | the dock             | line, then shifted plan|
|          | harbor that holds the start (Martinsen et al. 2019)       |                      |                        |
| A        | the decomposition region of the active waypoint (3.2.33) | the active waypoint  | shifted plan / line    |
| B        | largest convex land-free set + obstacle ellipses (3.2.34)| the dock             | road-map line, shifted |
| hybrid   | A, switched to B (and back) on evidence of failure (``planner.hybrid``)                                   |
"""
from __future__ import annotations

import numpy as np

from .base import PlanningMethod, ocp_settings
from .direct import DirectMethod
from .errors import PlannerConfigError
from .hybrid import HybridMethod, HybridSettings
from .method_a.method import MethodA
from .method_b.method import MethodB
from .ocp.models import PlanningModel

__all__ = ["make_method", "METHOD_NAMES"]


METHOD_NAMES = ("direct", "A", "B", "hybrid")


def make_method(scenario, model: PlanningModel) -> PlanningMethod:
    """The method a scenario asks for."""
    name = scenario.planner.method
    harbor = np.asarray(scenario.harbor.polygon, dtype=float)
    if name == "direct":
        # each obstacle cut adds at most one edge to the convex set
        n_edges = len(harbor) + sum(1 for o in scenario.obstacles if o.kind == "known")
        return DirectMethod(model, ocp_settings(scenario.planner, n_edges, vessel=scenario.vessel.model), harbor)
    if name == "A":
        return MethodA.from_scenario(scenario, model)
    if name == "B":
        return MethodB.from_scenario(scenario, model)
    if name == "hybrid":
        return HybridMethod(model, {"A": lambda: MethodA.from_scenario(scenario, model),
                                    "B": lambda: MethodB.from_scenario(scenario, model)},
                            hybrid_settings(scenario))
    raise PlannerConfigError(f"planner.method {name!r} is not available; available: {', '.join(METHOD_NAMES)}")


def hybrid_settings(scenario) -> HybridSettings:
    """The hybrid's triggers, scaled to the vessel, the planning period and the dock: a stall is no progress of
    max(1 m, a fifth of the hull length) on the pose error for 60 s of sim time, or for two planning periods
    where those are longer (a stall is seen at planning instants only, and two in a row confirm it: the Clipper
    open loop plans every 250 s, and six periods, the earlier rule, outlasted its 2000 s runs)."""
    from fmus.params import load_vessel

    hull = np.asarray(load_vessel(scenario.vessel.model).hull, dtype=float)
    length = float(np.ptp(hull[:, 0]))
    return HybridSettings(stall_s=max(60.0, 2.0 * scenario.planner.period_s), progress_m=max(1.0, 0.2 * length),
                          hull_length_m=length, dock_tolerance_m=scenario.dock.position_tolerance_m,
                          dock_tolerance_deg=scenario.dock.heading_tolerance_deg)
