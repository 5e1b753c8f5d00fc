"""planner.dynamic and ocp.problem.MovingEllipseConstraint: moving obstacles (issue 6), offline (no processes).

Prediction on sim time against the scenario's ground truth, the same-time conflict check, the stop-and-wait
policy step by step, the time-varying ellipse constraint on a small OCP (checked independently of the
planner's own geometry), and closed loops with the milliAmpere plant, the DP controller and methods A and B
under both policies, driven like the planner process: a sensor instant every second, a plan every 10 s and
whenever the map changes or the method asks (``wants_replan``).
"""
from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest
import shapely

from controller.dp import DPController
from controller.reference import PoseReference, TrajectoryReference
from fmus.milliampere import MilliAmpereModel as MilliAmperePlant
from fmus.params import load_vessel
from messages.scenario import scenario_from_dict
from messages.world import obstacle_polygon_at, obstacle_velocity_at
from planner.dynamic import (Conflict, DynamicSettings, PredictPolicy, WaitPolicy, crosses_plan, is_moving,
                             make_policy, moving_ellipse, predict)
from planner.errors import PlannerConfigError
from planner.base import PlanOutcome
from planner.geometry.ellipses import fit_ellipse
from planner.method_a.method import MethodA
from planner.method_b.method import MethodB
from planner.ocp.hull_points import HullPointMovingEllipseConstraint
from planner.ocp.models import planning_model
from planner.ocp.problem import (DockingOCP, HalfSpaceConstraint, MovingEllipse, MovingEllipseConstraint, OCPSettings,
                                 hold_plan)
from planner.registry import make_method
from planner.world import Obstacle, World


def square(cx: float, cy: float, side: float) -> list[list[float]]:
    h = side / 2
    return [[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]]


@pytest.fixture(scope="module")
def ma():
    return planning_model("milliampere")


def straight_plan(model, start, velocity, t0: float = 0.0, horizon: float = 60.0, n: int = 30):
    """A plan at constant velocity (m/s, world frame) from ``start`` = (x, y, psi), boundary states only."""
    base = hold_plan(np.r_[start, 0.0, 0.0, 0.0], horizon, n, model, t0=t0)
    x = base.x.copy()
    x[:, 0:2] = np.asarray(start[:2]) + (base.t - t0)[:, None] * np.asarray(velocity)
    x[:, 3] = math.hypot(*velocity)
    return dataclasses.replace(base, x=x, status="Solve_Succeeded")


def crossing(y0: float, x: float = 35.0, t: float = 0.0, oid: int = 7) -> Obstacle:
    """A 3 m square moving east (+y) at 1 m/s along x, its centre at y0 at t = 0, as seen at time t."""
    poly = np.asarray(square(x, y0, 3.0)) + np.array([0.0, t])
    return Obstacle(oid, poly, (0.0, 1.0), t)


# -- prediction and the conflict check ------------------------------------------------------------------------

def test_prediction_follows_the_ground_truth_on_sim_time():
    sc = scenario_from_dict({
        "name": "p", "vessel": {"model": "milliampere"},
        "harbor": {"polygon": [[0, 0], [60, 0], [60, 40], [0, 40]], "quay": [3, 0]},
        "obstacles": [{"polygon": square(30, 10, 3), "kind": "moving", "velocity": [0.5, -0.25]}],
        "start": {"pose": [50.0, 20.0, math.pi]}, "dock": {"pose": [2.4, 20.0, math.pi / 2]}}, "test")
    truth = sc.obstacles[0]
    seen_at = 12.0
    ob = Obstacle(3, obstacle_polygon_at(truth, seen_at), obstacle_velocity_at(truth, seen_at), seen_at)
    assert is_moving(ob) and not is_moving(Obstacle(1, ob.polygon, [0.0, 0.0]))
    times = [12.0, 13.5, 20.0, 47.0]
    got = predict(ob, times)
    assert got.shape == (4, 4, 2)
    for t, poly in zip(times, got):
        np.testing.assert_allclose(poly, obstacle_polygon_at(truth, t), atol=1e-12)


def test_crosses_plan_only_at_the_same_time(ma):
    hull = ma.hull
    plan = straight_plan(ma, (50.0, 20.0, math.pi), (-0.5, 0.0))  # at x = 35 at t = 30
    hit = crosses_plan(crossing(-10.0), plan, hull, 1.0)  # reaches y = 20 at t = 30
    assert isinstance(hit, Conflict) and hit.obstacle == 7
    assert 20.0 < hit.t < 30.0 and hit.distance_m < 1.0
    # the same plan sampled from after the meeting is clear
    assert crosses_plan(crossing(-10.0), plan, hull, 1.0, since=45.0) is None
    # it crosses the path at x = 35, but 30 s after the vessel was there
    assert crosses_plan(crossing(-40.0), plan, hull, 1.0) is None
    # far from the path
    assert crosses_plan(crossing(-10.0, x=80.0), plan, hull, 1.0) is None
    # the clearance counts: passing 2.1 m from the hull's side
    beside = Obstacle(1, np.asarray(square(35.0, 25.0, 3.0)), (0.0, 1e-9), 0.0)
    assert crosses_plan(beside, plan, hull, 1.0) is None
    assert crosses_plan(beside, plan, hull, 2.5) is not None


# -- stop and wait ----------------------------------------------------------------------------------------------

def outcome(plan) -> PlanOutcome:
    return PlanOutcome(plan, np.array([2.4, 20.0, math.pi / 2]), [("info", "method event", {})], {"waypoint": 1})


def world(*obstacles, length: float = 60.0) -> World:
    return World(np.array([[0, 0], [length, 0], [length, 40], [0, 40]], float), np.array([2.4, 20.0, math.pi / 2]),
                 tuple(obstacles), 0)


def test_wait_policy_holds_then_resumes_with_events_and_wait_time(ma):
    pol = WaitPolicy(ma.hull, DynamicSettings(sensor_range_m=40.0))
    x0 = np.array([50.0, 20.0, math.pi, 0.5, 0.0, 0.0])

    def hold(t):
        return lambda status: hold_plan(x0, 60.0, 30, ma, t0=t, status=status)

    plan0 = straight_plan(ma, x0[:3], (-0.5, 0.0), t0=0.0)
    out = pol.apply(0.0, x0, world(crossing(-10.0)), outcome(plan0), hold(0.0))
    assert pol.waiting and out.result.status == "wait" and out.result.success
    np.testing.assert_allclose(out.result.x[:, 0:3], np.tile(x0[:3], (31, 1)))
    assert np.all(out.result.x[:, 3:] == 0.0)
    kinds = [e[0] for e in out.events]
    assert kinds == ["info", "wait"] and out.events[1][2]["obstacle"] == 7
    assert out.info["wait"] is True and out.info["waypoint"] == 1

    # a sensor instant later the obstacle still meets the plan started now: no replan wanted
    assert not pol.wants_replan(1.0, x0, world(crossing(-10.0, t=1.0)))
    # a planning instant during the wait: still in the way, keep holding, no second wait event
    out = pol.apply(5.0, x0, world(crossing(-10.0, t=5.0)), outcome(straight_plan(ma, x0[:3], (-0.5, 0.0), 5.0)),
                    hold(5.0))
    assert out.result.status == "wait" and [e[0] for e in out.events] == ["info"]
    # at t = 14 the plan started then would still pass within 1.5 m, under the 2 m that resuming takes
    assert not pol.wants_replan(14.0, x0, world(crossing(-10.0, t=14.0)))
    assert pol.summary()["waiting"] and pol.summary()["wait_time_s"] == pytest.approx(14.0)
    # once the plan started now would pass behind the obstacle, the policy asks for a plan
    assert pol.wants_replan(16.0, x0, world(crossing(-10.0, t=16.0)))
    plan1 = straight_plan(ma, x0[:3], (-0.5, 0.0), t0=16.0)
    out = pol.apply(16.0, x0, world(crossing(-10.0, t=16.0)), outcome(plan1), hold(16.0))
    assert not pol.waiting and out.result is plan1
    resume = [e for e in out.events if e[0] == "resume"]
    assert len(resume) == 1 and resume[0][2]["waited_s"] == pytest.approx(16.0)
    s = pol.summary()
    assert s["waits"] == 1 and s["wait_time_s"] == pytest.approx(16.0) and s["dynamic_policy"] == "wait"
    # tracking the resumed plan: nothing to do
    assert not pol.wants_replan(15.0, x0, world(crossing(-10.0, t=15.0)))


def test_wait_policy_plans_around_an_obstacle_that_would_hit_the_vessel_holding(ma):
    pol = WaitPolicy(ma.hull, DynamicSettings(sensor_range_m=40.0), 1)
    assert isinstance(pol.pieces(1e-3)[0], MovingEllipseConstraint)
    x0 = np.array([25.9, 20.5, 2.59, 0.0, 0.0, 0.0])  # the bow reaches into the boat's lane at x = 20..24
    times = np.linspace(0.0, 60.0, 31)
    away = Obstacle(3, np.asarray(square(22.0, 4.0, 4.0)), (0.0, -1.0), 0.0)
    assert pol.spatial(0.0, x0, world(away), times) == {"moving_ellipses": []}
    coming = Obstacle(3, np.asarray(square(22.0, 4.0, 4.0)), (0.0, 1.0), 0.0)
    data = pol.spatial(0.0, x0, world(coming), times)
    assert len(data["moving_ellipses"]) == 1 and pol.included == [3]
    plan = straight_plan(ma, x0[:3], (0.3, -0.2))  # a plan made with the ellipse: out of the lane
    hold = lambda status: hold_plan(x0, 60.0, 30, ma, status=status)  # noqa: E731
    out = pol.apply(0.0, x0, world(coming), outcome(plan), hold)
    assert out.result is plan and [e[0] for e in out.events] == ["info", "evade"] and out.info["evade"]
    pol.spatial(2.0, x0, world(coming), times + 2.0)
    again = pol.apply(2.0, x0, world(coming), outcome(plan), hold)
    assert [e[0] for e in again.events] == ["info"]  # one event per evasion
    assert pol.summary()["evasions"] == 1 and pol.summary()["waits"] == 0


def test_wait_policy_ignores_obstacles_out_of_range_and_keeps_holding_on_a_failed_solve(ma):
    x0 = np.array([50.0, 20.0, math.pi, 0.5, 0.0, 0.0])
    plan0 = straight_plan(ma, x0[:3], (-0.5, 0.0))
    near = WaitPolicy(ma.hull, DynamicSettings(sensor_range_m=20.0))
    hold = lambda status: hold_plan(x0, 60.0, 30, ma, status=status)  # noqa: E731
    # 23 m from the CO at t = 10: out of a 20 m sensor's range, so no wait yet
    assert near.apply(10.0, x0, world(crossing(-10.0, t=10.0)), outcome(plan0), hold).result is plan0
    assert not near.wants_replan(10.0, x0, world(crossing(-10.0, t=10.0)))
    # 19 m at t = 15, and on a collision course with the plan being tracked: a plan now
    assert near.wants_replan(15.0, x0, world(crossing(-10.0, t=15.0)))
    pol = WaitPolicy(ma.hull, DynamicSettings(sensor_range_m=40.0))
    pol.apply(0.0, x0, world(crossing(-10.0)), outcome(plan0), hold)
    failed = dataclasses.replace(plan0, success=False, status="Infeasible_Problem_Detected")
    out = pol.apply(30.0, x0, world(crossing(-10.0, t=30.0)), outcome(failed), hold)
    assert pol.waiting and out.result.status == "wait"


def test_policy_settings_are_checked_and_the_default_does_nothing(ma):
    with pytest.raises(PlannerConfigError, match="dynamic_obstacles"):
        DynamicSettings(policy="dodge")
    with pytest.raises(PlannerConfigError, match="sensor_range_m"):
        DynamicSettings(sensor_range_m=0.0)
    none = make_policy(DynamicSettings(policy="predict"), ma.hull, 0)
    plan0 = straight_plan(ma, (50.0, 20.0, math.pi), (-0.5, 0.0))
    out = outcome(plan0)
    assert none.apply(0.0, np.zeros(6), world(crossing(-10.0)), out, lambda s: None) is out
    assert none.pieces(1e-3) == [] and not none.wants_replan(0.0, np.zeros(6), world(crossing(-10.0)))
    assert isinstance(make_policy(DynamicSettings(), ma.hull, 1), WaitPolicy)


# -- predict: the ellipses and the time-varying constraint ------------------------------------------------------

def test_predicted_ellipses_hold_the_grown_obstacle_at_every_boundary(ma):
    pol = PredictPolicy(ma.hull, DynamicSettings(policy="predict", sensor_range_m=40.0), 1,
                        expected=[square(0, 0, 3.0)])
    assert any(pol.splits) and pol.hull_chord < 2.5  # the 5 m sides are split
    assert isinstance(pol.pieces(1e-3)[0], HullPointMovingEllipseConstraint)
    x0 = np.array([50.0, 20.0, math.pi, 0.5, 0.0, 0.0])
    ob = crossing(-10.0, t=3.0)
    times = 3.0 + np.linspace(0.0, 60.0, 31)
    data = pol.spatial(3.0, x0, world(ob), times)
    (e,) = data["moving_ellipses"]
    assert e.centers.shape == (31, 2) and pol.included == [7]
    for k, t in enumerate(times):
        grown = shapely.Polygon(predict(ob, [t])[0]).buffer(pol.settings.clearance_m, quad_segs=16)
        assert np.all(e.level(np.asarray(grown.exterior.coords), k) <= 1.0 + 1e-9)
    # newly in range -> replan; after a plan that keeps clear -> not
    fresh = PredictPolicy(ma.hull, DynamicSettings(policy="predict", sensor_range_m=40.0), 1)
    assert fresh.wants_replan(3.0, x0, world(ob))
    far = straight_plan(ma, (50.0, 20.0, math.pi), (0.0, 0.0), t0=3.0)
    fresh.apply(3.0, x0, world(ob), outcome(far), lambda s: None)
    assert not fresh.wants_replan(4.0, x0, world(crossing(-10.0, t=4.0)))
    assert fresh.wants_replan(4.0, x0, world(crossing(-10.0, t=4.0), crossing(0.0, t=4.0, oid=8)))


def test_predict_holds_when_no_plan_keeps_clear_and_the_tracked_one_meets_the_obstacle(ma):
    pol = PredictPolicy(ma.hull, DynamicSettings(policy="predict", sensor_range_m=40.0), 1)
    x0 = np.array([50.0, 20.0, math.pi, 0.5, 0.0, 0.0])
    hold = lambda status: hold_plan(x0, 60.0, 30, ma, t0=0.0, status=status)  # noqa: E731
    tracked = straight_plan(ma, x0[:3], (-0.5, 0.0))
    assert pol.apply(0.0, x0, world(), outcome(tracked), hold).result is tracked
    failed = dataclasses.replace(tracked, success=False, status="Infeasible_Problem_Detected")
    # the failed solve is passed on while no obstacle in range meets the tracked plan ...
    assert pol.apply(0.0, x0, world(crossing(-60.0)), outcome(failed), hold).result is failed
    # ... and replaced by a hold when the tracked plan meets the obstacle
    out = pol.apply(0.0, x0, world(crossing(-10.0)), outcome(failed), hold)
    assert out.result.status == "hold" and out.result.success and out.info["fallback_hold"]
    assert pol.summary()["fallback_holds"] == 1 and pol.summary()["waits"] == 0


def test_an_ellipse_that_holds_the_hull_is_shrunk_to_admit_it():
    ob = Obstacle(1, np.asarray(square(0, 0, 2.0)), (1.0, 0.0), 0.0)
    hull_pts = np.array([[1.8, 0.0]])
    e = moving_ellipse(ob, [0.0, 1.0], clearance_m=1.0)
    assert e.level(hull_pts, 0)[0] < 1.0
    shrunk = moving_ellipse(ob, [0.0, 1.0], clearance_m=1.0, admit=hull_pts)
    assert 1.0 <= shrunk.level(hull_pts, 0)[0] < 1.01
    np.testing.assert_allclose(shrunk.centers, e.centers)


@pytest.fixture(scope="module")
def crossing_ocp(ma):
    """milliAmpere, T = 40 s, N = 20: from rest at (10, 30) heading north to (40, 30)."""
    st = OCPSettings(horizon_s=40.0, intervals=20, max_halfspaces=4)
    ocp = DockingOCP(ma, st, spatial=[HalfSpaceConstraint(4), MovingEllipseConstraint(1)])
    x0 = np.array([10.0, 30.0, 0.0, 0.0, 0.0, 0.0])
    goal = np.array([40.0, 30.0, 0.0])
    harbor = [[0, 0], [100, 0], [100, 60], [0, 60]]
    free = ocp.solve(x0, goal, polygon=harbor)
    assert free.success
    return ocp, x0, goal, harbor, free


def boat(x: float, y_at_20s: float) -> Obstacle:
    """A 2 m square boat moving east at 1 m/s along x, at y_at_20s at t = 20 s."""
    return Obstacle(1, np.asarray(square(x, y_at_20s - 20.0, 2.0)), (0.0, 1.0), 0.0)


def hull_world(hull, eta) -> np.ndarray:
    c, s = math.cos(eta[2]), math.sin(eta[2])
    return np.column_stack([eta[0] + c * hull[:, 0] - s * hull[:, 1], eta[1] + s * hull[:, 0] + c * hull[:, 1]])


def outside(hull, eta, center, a, b, angle) -> float:
    """Least (x'/a)^2 + (y'/b)^2 of the hull vertices at ``eta`` against an ellipse, by hand."""
    d = hull_world(hull, eta) - np.asarray(center)
    c, s = math.cos(angle), math.sin(angle)
    return float(np.min(((c * d[:, 0] + s * d[:, 1]) / a) ** 2 + ((-s * d[:, 0] + c * d[:, 1]) / b) ** 2))


def test_moving_ellipse_constraint_keeps_every_vertex_outside_at_every_node(ma, crossing_ocp):
    ocp, x0, goal, harbor, free = crossing_ocp
    ob = boat(14.0, 30.0)  # crosses the free plan's path when the vessel is there
    e0 = fit_ellipse(ob.polygon, 0.5)
    me = MovingEllipse.constant_velocity(e0.center, ob.velocity, ocp.times, e0.semi_axes[0], e0.semi_axes[1],
                                         e0.angle)
    centers = [e0.center + np.array([0.0, 1.0]) * t for t in ocp.times]
    a, b, ang = e0.semi_axes[0], e0.semi_axes[1], e0.angle
    free_levels = [outside(ma.hull, free.x[k, :3], centers[k], a, b, ang) for k in range(1, 21)]
    assert min(free_levels) < 0.5  # without the constraint the hull runs into the boat
    res = ocp.solve(x0, goal, polygon=harbor, spatial={"moving_ellipses": [me]})
    assert res.success and res.slack_max == 0.0
    levels = [outside(ma.hull, res.x[k, :3], centers[k], a, b, ang) for k in range(1, 21)]
    assert min(levels) >= 1.0 - 1e-6
    assert min(levels) < 1.0 + 1e-3  # active: the plan waits for the boat just as long as it must
    # and the polygon never holds the hull at those nodes
    for k in range(1, 21):
        body = shapely.Polygon(hull_world(ma.hull, res.x[k, :3]))
        assert body.distance(shapely.Polygon(predict(ob, [ocp.times[k]])[0])) > 0.4


def test_moving_ellipse_far_away_or_absent_gives_the_unconstrained_plan(crossing_ocp):
    ocp, x0, goal, harbor, free = crossing_ocp
    ob = boat(90.0, 30.0)
    e0 = fit_ellipse(ob.polygon, 0.5)
    me = MovingEllipse.constant_velocity(e0.center, ob.velocity, ocp.times, *e0.semi_axes, e0.angle)
    far = ocp.solve(x0, goal, polygon=harbor, spatial={"moving_ellipses": [me]})
    padding = ocp.solve(x0, goal, polygon=harbor, spatial={"moving_ellipses": []})
    for res in (far, padding):
        assert res.success
        np.testing.assert_allclose(res.x, free.x, atol=1e-5)


def test_moving_ellipse_data_is_checked(ma, crossing_ocp):
    ocp, x0, goal, harbor, _ = crossing_ocp
    short = MovingEllipse(np.zeros((5, 2)), 1.0, 1.0)
    with pytest.raises(PlannerConfigError, match="centres"):
        ocp.solve(x0, goal, polygon=harbor, spatial={"moving_ellipses": [short]})
    ok = MovingEllipse(np.zeros((21, 2)), 1.0, 1.0)
    with pytest.raises(PlannerConfigError, match="built for 1"):
        ocp.solve(x0, goal, polygon=harbor, spatial={"moving_ellipses": [ok, ok]})
    with pytest.raises(PlannerConfigError, match="twice"):
        ocp.solve(x0, goal, polygon=harbor, spatial={"polygon": harbor})
    with pytest.raises(PlannerConfigError, match="semi-axes"):
        MovingEllipse(np.zeros((21, 2)), 0.0, 1.0)
    with pytest.raises(PlannerConfigError, match="no interval count"):
        _ = MovingEllipseConstraint(1).n_params
    bound = MovingEllipseConstraint(1, intervals=20)
    with pytest.raises(PlannerConfigError, match="N=20"):
        DockingOCP(ma, OCPSettings(horizon_s=40.0, intervals=10, max_halfspaces=4),
                   spatial=[HalfSpaceConstraint(4), bound])


def test_moving_ellipse_at_collocation_points_moves_between_boundaries(ma):
    st = OCPSettings(horizon_s=40.0, intervals=20, max_halfspaces=4, spatial_at_collocation=True)
    ocp = DockingOCP(ma, st, spatial=[HalfSpaceConstraint(4), MovingEllipseConstraint(1)])
    x0 = np.array([10.0, 30.0, 0.0, 0.0, 0.0, 0.0])
    ob = boat(14.0, 30.0)
    e0 = fit_ellipse(ob.polygon, 0.5)
    me = MovingEllipse.constant_velocity(e0.center, ob.velocity, ocp.times, *e0.semi_axes, e0.angle)
    res = ocp.solve(x0, [40.0, 30.0, 0.0], polygon=[[0, 0], [100, 0], [100, 60], [0, 60]],
                    spatial={"moving_ellipses": [me]})
    assert res.success
    h = 2.0
    for k in range(20):
        for j, tau in enumerate(res.tau_root[1:]):
            t = (k + tau) * h
            level = outside(ma.hull, res.xc[k, j, :3], e0.center + np.array([0.0, t]), *e0.semi_axes, e0.angle)
            assert level >= 1.0 - 1e-6


# -- the methods ----------------------------------------------------------------------------------------------

CROSSING_Y0 = -33.0
"""Where the boat's centre is at t = 0: it crosses the vessel's straight route at x = 45 when the vessel gets
there (~55 s), so stop-and-wait must stop and predict must pass behind or ahead."""


def scenario(method: str, policy: str, y0: float = CROSSING_Y0, obstacles=()):
    return scenario_from_dict({
        "name": "crossing_boat", "vessel": {"model": "milliampere"},
        "harbor": {"polygon": [[0, 0], [80, 0], [80, 40], [0, 40]], "quay": [3, 0]},
        "obstacles": [*obstacles, {"name": "boat", "polygon": square(45.0, y0, 3.0), "kind": "moving",
                                   "velocity": [0.0, 1.0]}],
        "start": {"pose": [70.0, 20.0, math.pi]}, "dock": {"pose": [2.4, 20.0, math.pi / 2]},
        "sensor": {"range_m": 20.0, "rate_hz": 1.0},
        "planner": {"method": method, "period_s": 10, "horizon_s": 60, "intervals": 30, "margin_m": 0.3,
                    "dynamic_obstacles": policy},
        "run": {"max_time_s": 320}}, "tests/unit/test_dynamic.py")


def test_from_scenario_wires_the_policy_into_both_methods(ma):
    for name, cls in (("A", MethodA), ("B", MethodB)):
        wait = make_method(scenario(name, "wait"), ma)
        pred = make_method(scenario(name, "predict"), ma)
        assert isinstance(wait, cls) and isinstance(wait.dynamic, WaitPolicy)
        assert isinstance(pred.dynamic, PredictPolicy) and pred.dynamic.max_count == 1
        assert pred.dynamic.settings.sensor_range_m == 20.0 and pred.dynamic.settings.clearance_m == 1.0
        assert wait.summary()["dynamic_policy"] == "wait" and pred.summary()["waits"] == 0
        x0 = np.array([70.0, 20.0, math.pi, 0.0, 0.0, 0.0])
        w = world(crossing(CROSSING_Y0, x=45.0, t=20.0), length=80.0)
        out = pred.plan(20.0, x0, w)
        assert out.result.success
        ocp = pred.ocp if name == "B" else next(iter(pred._ocps.values()))
        assert any(isinstance(c, MovingEllipseConstraint) for c in ocp.spatial)
        plain = make_method(scenario_from_dict({
            "name": "plain", "vessel": {"model": "milliampere"},
            "harbor": {"polygon": [[0, 0], [80, 0], [80, 40], [0, 40]], "quay": [3, 0]},
            "start": {"pose": [70.0, 20.0, math.pi]}, "dock": {"pose": [2.4, 20.0, math.pi / 2]},
            "planner": {"method": name}}, "test"), ma)
        assert plain.dynamic.pieces(1e-3) == [] and not plain.wants_replan(0.0, x0, w)


@dataclasses.dataclass
class Run:
    docked_at: float | None
    min_distance_m: float
    """Least distance (m) between the simulated hull and the boat's true polygon at the same time."""
    summary: dict
    events: list
    plans: int
    cruise_speed_min: float
    """Least speed (m/s) while the CO is between x = 15 and 60 m (the stretch across the boat's lane)."""
    statuses: tuple = ()
    """Every plan's (solver, status)."""


@functools.lru_cache(maxsize=None)
def closed_loop(method: str, policy: str) -> Run:
    """The crossing scenario in plain Python, like the planner process: the sensor sees the boat within 20 m
    every second (polygon at that time, velocity), plans every 10 s and whenever the method asks, the DP
    controller tracks the latest good plan at 10 Hz on the milliAmpere simulation model."""
    sc = scenario(method, policy)
    p = load_vessel(sc.vessel.model)
    model = planning_model(sc.vessel.model)
    meth = make_method(sc, model)
    harbor, dock = np.asarray(sc.harbor.polygon, dtype=float), np.asarray(sc.dock.pose, dtype=float)
    plant, dt = MilliAmperePlant(p), sc.run.step_s
    ctrl = DPController(p, dt=dt)
    x = np.r_[sc.start.pose, 0.0, 0.0, 0.0]
    ref, good = PoseReference(sc.start.pose), None
    w = World(harbor, dock, (), 0)
    half = float(np.ptp(p.hull[:, 0])) / 2
    held, docked, closest, events, plans, slowest = 0.0, None, math.inf, [], 0, math.inf
    statuses: list[tuple[str, str]] = []
    for k in range(int(round(sc.run.max_time_s / dt))):
        t = k * dt
        sensor = k % sc.steps_per_sensor == 0
        if sensor:
            here = shapely.Point(x[:2])
            seen = tuple(Obstacle(i, obstacle_polygon_at(o, t), obstacle_velocity_at(o, t), t)
                         for i, o in enumerate(sc.obstacles)
                         if shapely.distance(here, shapely.Polygon(obstacle_polygon_at(o, t))) <= sc.sensor.range_m)
            w = dataclasses.replace(w, obstacles=seen)
        if k % sc.steps_per_plan == 0 or (sensor and meth.wants_replan(t, x, w)):
            out = meth.plan(t, x, w)
            plans += 1
            statuses.append((out.result.solver, out.result.status))
            events += [(round(t, 1), kind, data) for kind, _, data in out.events]
            if out.result.success:
                good = out.result
                ref = TrajectoryReference.from_arrays(good.t, good.eta, good.nu, tau_ff=good.tau)
            elif good is None or good.t[-1] <= t:
                ref = PoseReference(x[:3].copy())
        o = ctrl.step(x[:3], x[3:], ref.at(t))
        x = plant.advance(x, [o.commands[n] for n in p.commands], dt)
        if 15.0 < x[0] < 60.0:
            slowest = min(slowest, math.hypot(x[3], x[4]))
        body = shapely.Polygon(hull_world(p.hull, x[:3]))
        for ob in sc.obstacles:
            closest = min(closest, body.distance(shapely.Polygon(obstacle_polygon_at(ob, t + dt))))
        at_rest = math.hypot(x[3], x[4]) < sc.dock.speed_tolerance and abs(x[5]) * half < sc.dock.speed_tolerance
        close = (math.hypot(x[0] - dock[0], x[1] - dock[1]) < sc.dock.position_tolerance_m
                 and abs(math.remainder(x[2] - dock[2], 2 * math.pi)) < math.radians(sc.dock.heading_tolerance_deg))
        held = held + dt if (close and at_rest) else 0.0
        if held >= sc.dock.hold_s - 1e-9:
            docked = t + dt - sc.dock.hold_s
            break
    return Run(docked, closest, meth.summary(), events, plans, slowest, tuple(statuses))


@pytest.mark.slow
@pytest.mark.parametrize("method", ["A", "B"])
def test_wait_stops_for_the_boat_and_docks_without_collision(method):
    run = closed_loop(method, "wait")
    assert run.docked_at is not None
    assert run.min_distance_m > 0.5
    assert run.summary["waits"] >= 1 and run.summary["wait_time_s"] > 0.0
    assert run.cruise_speed_min < 0.05  # it stopped
    kinds = [e[1] for e in run.events]
    assert "wait" in kinds and "resume" in kinds and kinds.index("wait") < kinds.index("resume")
    assert all("obstacle" in e[2] for e in run.events if e[1] == "wait")
    resumed = [e[2]["waited_s"] for e in run.events if e[1] == "resume"]
    assert sum(resumed) == pytest.approx(run.summary["wait_time_s"])


@pytest.mark.slow
@pytest.mark.parametrize("method", ["A", "B"])
def test_predict_passes_the_boat_without_stopping_and_docks_no_later_than_wait(method):
    run, wait = closed_loop(method, "predict"), closed_loop(method, "wait")
    assert run.docked_at is not None
    assert run.min_distance_m > 0.5
    assert run.summary["waits"] == 0 and run.summary["dynamic_policy"] == "predict"
    assert run.cruise_speed_min > 0.2
    assert run.docked_at <= wait.docked_at
    if method == "B":  # B's default solver is RTI (solver = "auto"): the boat's arrival is solved by IPOPT, the rest by RTI
        # (without that restart RTI kept behind the boat: slowest 0.10 m/s, docked at 229.2 s, after wait's 225.6 s)
        entered = [st for sv, st in run.statuses if "a moving obstacle entered the plan" in st]
        assert entered and any(st == "RTI_Step" for _, st in run.statuses), run.statuses
    print(f"method {method}: docked at {run.docked_at:.1f} s (predict) vs {wait.docked_at:.1f} s (wait, "
          f"{wait.summary['wait_time_s']:.0f} s waiting); closest {run.min_distance_m:.2f} / "
          f"{wait.min_distance_m:.2f} m; slowest {run.cruise_speed_min:.2f} / {wait.cruise_speed_min:.2f} m/s")
