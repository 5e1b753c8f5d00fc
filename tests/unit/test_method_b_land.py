"""Method B keeps land hard: the slack of its harbor rows may buy off the margin, never the water's edge."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from messages.scenario import load_scenario
from planner.geometry.polygons import hull_at_pose
from planner.method_b.method import MethodB
from planner.ocp.models import planning_model
from planner.ocp.problem import DockingOCP, OCPSettings, polygon_halfspaces

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
BOX = np.array([[0.0, 0.0], [40.0, 0.0], [40.0, 20.0], [0.0, 20.0]])


def test_b_bounds_the_land_slack_by_the_margin():
    for name, vessel in (("milliampere_obstacles_closed_loop.toml", "milliampere"),
                         ("clipper_obstacles_open_loop.toml", "northern_clipper")):
        sc = load_scenario(SCENARIOS / name)
        sc = replace(sc, planner=replace(sc.planner, method="B"))
        m = MethodB.from_scenario(sc, planning_model(vessel))
        want = min(sc.planner.max_slack_m if sc.planner.max_slack_m is not None else np.inf, m.settings.margin_m)
        assert m.settings.slack_max == want


def test_a_goal_beyond_the_edge_pulls_a_plan_onto_land_only_with_unbounded_slack():
    """The goal 6 m beyond the edge y = 20 and slack priced low (as where a hard ellipse outbids it, which is how
    B's plan ran 14.9 m into land): with unbounded slack the plan's hull leaves the water; with the slack bounded
    by the margin it stops inside, the margin used up at most."""
    model = planning_model("milliampere")
    A, b = polygon_halfspaces(BOX)
    x0, goal, margin = np.array([20.0, 10.0, 1.5708, 0, 0, 0]), np.array([20.0, 26.0, 1.5708]), 0.3
    out = {}
    for cap in (np.inf, margin):
        ocp = DockingOCP(model, OCPSettings(horizon_s=60.0, intervals=20, max_halfspaces=4, margin_m=margin,
                                            slack_max=cap))
        res = ocp.solve(x0, goal, polygon=BOX, weights=replace(ocp.objective.weights, slack=0.01))
        assert res.success, res.status
        pts = hull_at_pose(model.hull, res.eta)  # (N+1, n, 2) at the constrained instants
        out[cap] = float(np.max(np.einsum("rk,tnk->trn", A, pts) - b[None, :, None]))
    assert out[np.inf] > 0.5  # on land
    assert out[margin] <= 1e-6  # in the water
