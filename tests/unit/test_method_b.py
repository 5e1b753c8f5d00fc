"""Method B: plan_roadmap, straight-line initial guess, ellipse constraints, convex spatial set
(planner.method_b.route, planner.geometry.ellipses)."""
from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely import affinity
from shapely.geometry import LineString, Point, Polygon, box

from fmus.params import load_vessel
from planner.errors import PlanInfeasible, PlannerConfigError
from planner.geometry.ellipses import Ellipse, ellipse_constraint_value, fit_ellipse
from planner.method_b.route import RoadmapPlan, initial_guess, largest_convex_free_set, plan_roadmap

MILLIAMPERE_HULL = np.array([[2.5, -1.4], [2.5, 1.4], [-2.5, 1.4], [-2.5, -1.4]])


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


# --------------------------------------------------------------------------------------------------------------
# plan_roadmap
# --------------------------------------------------------------------------------------------------------------


def test_plan_roadmap_milliampere_harbor():
    harbor = box(0, 0, 100, 60)
    obstacles = [box(30, 15, 40, 25), box(50, 33, 60, 43), box(70, 20, 80, 30)]
    start, dock = (10.0, 30.0, 0.0), (98.6, 30.0, math.pi / 2)
    plan = plan_roadmap(harbor, obstacles, start, dock, load_vessel("milliampere"))
    assert isinstance(plan, RoadmapPlan) and not plan.no_path and plan.reason == ""
    assert all(t.shape == (3, 2) for t in plan.triangles)
    assert plan.nodes.shape == (len(plan.triangles), 2)
    assert plan.edges.ndim == 2 and plan.edges.shape[1] == 2 and plan.edges.max() < len(plan.nodes)
    assert plan.path.shape[1] == 2 and plan.waypoints.shape[1] == 2
    np.testing.assert_array_equal(plan.waypoints[[0, -1]], [start[:2], dock[:2]])
    np.testing.assert_array_equal(plan.path[[0, -1]], [start[:2], dock[:2]])
    assert plan.inflation == plan.full_inflation == pytest.approx(1.4)
    assert plan.pose_radius == pytest.approx(2.5 + 1.4)
    with pytest.raises(AttributeError):
        plan.no_path = True  # frozen


def test_plan_roadmap_clipper_transit():
    harbor = box(0, 0, 500, 250)
    obstacles = [box(160, 70, 230, 180), affinity.rotate(box(320, 110, 380, 150), 35)]
    start, dock = (40.0, 125.0, 0.0), (491.0, 125.0, math.pi / 2)
    plan = plan_roadmap(harbor, obstacles, start, dock, load_vessel("northern_clipper"), margin=2.0)
    assert not plan.no_path and plan.inflation == pytest.approx(11.0)
    assert len(plan.waypoints) >= 3  # the direct line is blocked
    free = harbor.difference(shapely.union_all(obstacles))
    for a, b in zip(plan.waypoints[:-1], plan.waypoints[1:]):
        assert free.covers(LineString([a, b]))


def test_plan_roadmap_rejects_bad_input():
    with pytest.raises(PlannerConfigError, match="start_pose"):
        plan_roadmap(box(0, 0, 10, 10), [], (1, 1), (5, 5, 0), MILLIAMPERE_HULL)
    with pytest.raises(PlannerConfigError, match="margin"):
        plan_roadmap(box(0, 0, 10, 10), [], (1, 1, 0), (5, 5, 0), MILLIAMPERE_HULL, margin=-1)


# --------------------------------------------------------------------------------------------------------------
# initial_guess
# --------------------------------------------------------------------------------------------------------------


def _polyline_point(pts: np.ndarray, s: float) -> np.ndarray:
    return np.asarray(LineString(pts).interpolate(s).coords[0])


def test_initial_guess_straight_segments_constant_speed_and_hold():
    start, dock = (10.0, 30.0, 0.3), (98.6, 30.0, math.pi / 2)
    wps = np.array([[10.0, 30.0], [40.0, 55.0], [80.0, 50.0], [98.6, 30.0]])
    horizon, n = 120.0, 240
    t, eta, nu = initial_guess(wps, start, dock, horizon, n)
    assert t.shape == (n + 1,) and eta.shape == (n + 1, 3) and nu.shape == (n + 1, 3)
    np.testing.assert_allclose(t, np.linspace(0, horizon, n + 1))
    np.testing.assert_array_equal(eta[0], start)
    np.testing.assert_allclose(eta[-1, :2], dock[:2])
    assert wrap(eta[-1, 2] - dock[2]) == pytest.approx(0.0, abs=1e-12)
    length = LineString(wps).length
    speed = length / (0.8 * horizon)
    arc = np.minimum(speed * t, length)
    moving = speed * t < length
    for i in range(n + 1):
        np.testing.assert_allclose(eta[i, :2], _polyline_point(wps, arc[i]), atol=1e-9)
    # body-frame velocity rotates to the course at the cruise speed; at rest once arrived
    psi = eta[:, 2]
    vn = np.cos(psi) * nu[:, 0] - np.sin(psi) * nu[:, 1]
    ve = np.sin(psi) * nu[:, 0] + np.cos(psi) * nu[:, 1]
    np.testing.assert_allclose(np.hypot(vn, ve)[moving], speed)
    assert np.all(nu[~moving] == 0.0) and np.count_nonzero(~moving) >= int(0.2 * n)
    seg = np.diff(wps, axis=0)
    cum = np.concatenate([[0], np.cumsum(np.linalg.norm(seg, axis=1))])
    course = np.arctan2(seg[:, 1], seg[:, 0])
    for k in range(len(seg)):
        on = moving & (arc > cum[k] + 1e-9) & (arc < cum[k + 1] - 1e-9)
        np.testing.assert_allclose(np.arctan2(ve[on], vn[on]), course[k], atol=1e-9)
        mid = moving & (arc >= cum[k] + 0.4 * (cum[k + 1] - cum[k])) & (arc <= cum[k] + 0.6 * (cum[k + 1] - cum[k]))
        assert np.any(mid)
        np.testing.assert_allclose(wrap(psi[mid] - course[k]), 0.0, atol=1e-9)  # heading along the segment
    # yaw rate is the slope of the heading: exact wherever consecutive samples share one linear piece
    h = t[1] - t[0]
    same = moving[:-1] & moving[1:] & np.isclose(nu[:-1, 2], nu[1:, 2])
    np.testing.assert_allclose(np.diff(psi)[same], nu[:-1, 2][same] * h, atol=1e-9)


def test_initial_guess_heading_is_unwrapped_and_shortest_turns():
    start, dock = (50.0, 50.0, 3.0), (10.0, 10.0, 0.0)
    wps = np.array([[10.0, 52.0]])  # start and dock get added: courses ~3.09 rad, then south (-pi/2)
    t, eta, nu = initial_guess(wps, start, dock, 100.0, 400)
    psi = eta[:, 2]
    assert psi[0] == 3.0
    assert np.max(np.abs(np.diff(psi))) < 0.1  # continuous: no 2 pi jumps
    assert psi[-1] == pytest.approx(2 * math.pi)  # 3.09 -> 3 pi / 2 -> 2 pi, each the short way
    np.testing.assert_allclose(eta[-1, :2], dock[:2])


def test_initial_guess_given_speed_and_errors():
    start, dock = (0.0, 0.0, 0.0), (30.0, 40.0, 0.0)
    t, eta, nu = initial_guess(np.zeros((0, 2)), start, dock, 100.0, 100, speed=1.0)
    moving = np.linalg.norm(nu[:, :2], axis=1) > 0
    assert np.allclose(np.linalg.norm(nu[moving, :2], axis=1), 1.0)
    assert t[moving].max() < 50.0 <= t[~moving].min()  # 50 m at 1 m/s
    with pytest.raises(PlannerConfigError, match="speed >= 0.5"):
        initial_guess(np.zeros((0, 2)), start, dock, 100.0, 100, speed=0.4)
    with pytest.raises(PlannerConfigError, match="intervals"):
        initial_guess(np.zeros((0, 2)), start, dock, 100.0, 0)


def test_initial_guess_turn_in_place_when_start_is_the_dock():
    pose = (5.0, 5.0, 0.0)
    t, eta, nu = initial_guess(np.zeros((0, 2)), pose, (5.0, 5.0, -1.0), 10.0, 10)
    np.testing.assert_allclose(eta[:, :2], 5.0)
    assert eta[0, 2] == 0.0 and eta[-1, 2] == pytest.approx(-1.0)
    assert np.all(nu[:, :2] == 0.0)


def test_initial_guess_from_a_plan():
    harbor = box(0, 0, 100, 60)
    obstacles = [box(82, 24, 92, 36), box(40, 25, 50, 35)]
    start, dock = (10.0, 30.0, 0.0), (98.6, 30.0, math.pi / 2)
    plan = plan_roadmap(harbor, obstacles, start, dock, MILLIAMPERE_HULL)
    t, eta, nu = initial_guess(plan.waypoints, start, dock, 120.0, 60)
    np.testing.assert_array_equal(eta[0], start)
    np.testing.assert_allclose(eta[-1, :2], dock[:2])
    free = harbor.difference(shapely.union_all(obstacles))
    assert free.covers(LineString(eta[:, :2]))


# --------------------------------------------------------------------------------------------------------------
# Ellipses (eq. 3.2.20-3.2.21)
# --------------------------------------------------------------------------------------------------------------


def test_fit_ellipse_square_is_circumscribed_circle():
    e = fit_ellipse(box(30, 15, 40, 25))
    np.testing.assert_allclose(e.center, [35, 20])
    np.testing.assert_allclose(e.semi_axes, [10 / math.sqrt(2)] * 2)


def test_fit_ellipse_rotated_rectangle():
    rect = affinity.translate(affinity.rotate(box(-6, -2, 6, 2), 30, origin=(0, 0)), 50, 20)
    e = fit_ellipse(rect)
    np.testing.assert_allclose(e.center, [50, 20], atol=1e-9)
    np.testing.assert_allclose(e.semi_axes, [6 * math.sqrt(2), 2 * math.sqrt(2)])
    assert wrap(2 * (e.angle - math.radians(30))) == pytest.approx(0.0, abs=1e-9)
    np.testing.assert_allclose(e.level(np.asarray(rect.exterior.coords)), 1.0)


def _random_convex(rng):
    g = shapely.MultiPoint(rng.normal(0, rng.uniform(2, 10), (int(rng.integers(3, 12)), 2))).convex_hull
    return affinity.translate(affinity.rotate(g, rng.uniform(0, 180), origin=(0, 0)), *rng.uniform(-100, 100, 2))


def test_fit_ellipse_encloses_random_convex_obstacles_and_beats_the_rectangle_bound():
    rng = np.random.default_rng(7)
    for _ in range(15):
        poly = _random_convex(rng)
        if poly.geom_type != "Polygon":
            continue
        e = fit_ellipse(poly)
        verts = np.asarray(poly.exterior.coords)
        assert np.all(e.level(verts) <= 1.0 + 1e-9)  # vertices inside or on: the polygon is inside
        rect = shapely.oriented_envelope(poly)
        assert math.pi * e.semi_axes.prod() <= math.pi * 2 * rect.area / 4 * (1 + 1e-6)
        assert e.semi_axes[0] >= e.semi_axes[1] > 0 and -math.pi / 2 < e.angle <= math.pi / 2


@pytest.mark.parametrize("margin", [0.5, 3.0])
def test_fit_ellipse_margin_encloses_grown_obstacle(margin):
    rng = np.random.default_rng(3)
    for poly in (box(0, 0, 10, 4), _random_convex(rng), Polygon([(0, 0), (10, 0), (0, 6)])):
        e = fit_ellipse(poly, hull_margin=margin)
        fine = poly.buffer(margin, quad_segs=256)  # points within the margin, sampled densely
        assert np.all(e.level(np.asarray(fine.exterior.coords)) <= 1.0 + 1e-9)
        assert np.all(e.level(np.asarray(poly.exterior.coords)) < 1.0)
    p, q = 5.0, 2.0
    e = fit_ellipse(box(0, 0, 2 * p, 2 * q), hull_margin=1.0)
    assert np.all(e.semi_axes <= math.sqrt(2) * np.array([p + 1.0, q + 1.0]) * 1.01)


def test_ellipse_constraint_value_signs():
    e = Ellipse(np.array([10.0, 5.0]), np.array([4.0, 2.0]), math.radians(40))
    c, s = math.cos(e.angle), math.sin(e.angle)
    on = e.center + np.array([[4 * c, 4 * s], [-2 * s, 2 * c]])
    np.testing.assert_allclose(ellipse_constraint_value(e, on, 1e-6), 0.0, atol=1e-12)
    assert ellipse_constraint_value(e, e.center[None], 1e-3)[0] > 0  # inside violates eq. 3.2.21
    assert np.all(ellipse_constraint_value(e, e.center + np.array([[10.0, 0], [0, 10.0]]), 1e-3) < 0)
    sq = box(0, 0, 10, 10)
    fitted = fit_ellipse(sq)
    # the obstacle's vertices are inside or on the ellipse: the constraint there is >= 0, never satisfied strictly
    assert np.all(ellipse_constraint_value(fitted, np.asarray(sq.exterior.coords), 1e-6) >= -1e-12)
    with pytest.raises(PlannerConfigError, match="eps"):
        ellipse_constraint_value(e, on, 0.0)


# --------------------------------------------------------------------------------------------------------------
# Convex spatial set S_s (eq. 3.2.22-3.2.23)
# --------------------------------------------------------------------------------------------------------------


def test_convex_harbor_is_its_own_spatial_set():
    harbor = box(0, 0, 100, 60)
    s_s = largest_convex_free_set(harbor, [(10, 30), (98.6, 30)])
    assert s_s.equals(harbor)


@pytest.mark.parametrize(
    "keep, expected",
    [([(10, 10), (90, 20)], box(0, 0, 100, 40)), ([(10, 10), (20, 90)], box(0, 0, 40, 100))],
)
def test_l_shaped_harbor_gives_the_arm_holding_both_poses(keep, expected):
    harbor = Polygon([(0, 0), (100, 0), (100, 40), (40, 40), (40, 100), (0, 100)])
    s_s = largest_convex_free_set(harbor, keep)
    assert s_s.convex_hull.area - s_s.area <= 1e-9 * s_s.area
    assert harbor.buffer(1e-6).covers(s_s)
    assert all(s_s.covers(Point(p)) for p in keep)
    assert s_s.symmetric_difference(expected).area <= 1e-5


def test_harbor_with_pier_notch():
    harbor = Polygon([(0, 0), (200, 0), (200, 120), (120, 120), (120, 80), (110, 80), (110, 120), (0, 120)])
    s_s = largest_convex_free_set(harbor, [(20, 60), (190, 60)])
    assert s_s.area == pytest.approx(200 * 80, rel=1e-6)
    assert harbor.buffer(1e-6).covers(s_s)


def test_random_nonconvex_harbors_give_convex_subsets():
    rng = np.random.default_rng(5)
    done = 0
    for _ in range(40):
        ang = np.sort(rng.uniform(0, 2 * math.pi, 9))
        rad = rng.uniform(40, 100, 9)
        harbor = Polygon(np.column_stack([rad * np.cos(ang), rad * np.sin(ang)]))
        if not harbor.is_valid or harbor.convex_hull.area - harbor.area < 1.0:
            continue
        keep = rng.uniform(-20, 20, (2, 2))
        if not harbor.covers(LineString(keep)):
            continue
        s_s = largest_convex_free_set(harbor, keep)
        assert s_s.convex_hull.area - s_s.area <= 1e-7 * s_s.area
        assert harbor.buffer(1e-6).covers(s_s)
        assert all(s_s.covers(Point(p)) for p in keep)
        done += 1
    assert done >= 10


def test_land_between_the_poses_is_infeasible():
    harbor = Polygon([(0, 0), (100, 0), (100, 40), (40, 40), (40, 100), (0, 100)])
    with pytest.raises(PlanInfeasible, match="use method A"):
        largest_convex_free_set(harbor, [(90, 10), (10, 90)])
    with pytest.raises(PlannerConfigError, match="outside"):
        largest_convex_free_set(harbor, [(90, 90)])
