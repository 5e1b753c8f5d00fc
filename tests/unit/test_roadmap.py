"""Method B's road map: CDT coverage, medial-axis graph, hull-aware waypoint reduction (planner.method_b.roadmap)."""
from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely import affinity
from shapely.geometry import LineString, Point, Polygon, box

from fmus.params import load_vessel
from planner.errors import PlannerConfigError
from planner.geometry.polygons import coerce_polygon, free_space_polygon, hull_half_width
from planner.method_b.roadmap import (
    SegmentChecker,
    medial_axis,
    reduce_waypoints,
    route,
    triangle_quality,
    triangulate,
)
from planner.method_b.route import plan_roadmap

MILLIAMPERE_HULL = np.array([[2.5, -1.4], [2.5, 1.4], [-2.5, 1.4], [-2.5, -1.4]])
CLIPPER_HULL = np.array([[38.1, 0.0], [28.0, 9.0], [-38.1, 9.0], [-38.1, -9.0], [28.0, -9.0]])


def milliampere_harbor():
    """Thesis 4.2-like: 100 x 60 m harbor (x north), quay on the north edge, three 10 m squares in between."""
    harbor = box(0, 0, 100, 60)
    obstacles = [box(30, 15, 40, 25), box(50, 33, 60, 43), box(70, 20, 80, 30)]
    return harbor, obstacles, (10.0, 30.0, 0.0), (98.6, 30.0, math.pi / 2)


def clipper_harbor():
    """Thesis 4.1-like: ~450 m transit, obstacles across the direct line to a quay on the north edge."""
    harbor = box(0, 0, 500, 250)
    obstacles = [box(160, 70, 230, 180), affinity.rotate(box(320, 110, 380, 150), 35), box(330, 200, 360, 250)]
    return harbor, obstacles, (40.0, 125.0, 0.0), (491.0, 125.0, math.pi / 2)


def random_scenario(rng: np.random.Generator, half_width: float):
    """A 150 x 100 m harbor with 3-8 convex obstacles (squares, rotated rectangles, random hulls), two free poses."""
    harbor = box(0, 0, 150, 100)
    obstacles: list[Polygon] = []
    n = int(rng.integers(3, 9))
    for _ in range(200):
        if len(obstacles) == n:
            break
        kind = int(rng.integers(3))
        c = rng.uniform([15, 10], [135, 90])
        if kind == 0:
            g = box(-5, -5, 5, 5)
        elif kind == 1:
            g = box(-rng.uniform(4, 12), -rng.uniform(1, 4), rng.uniform(4, 12), rng.uniform(1, 4))
        else:
            g = shapely.MultiPoint(rng.normal(0, 5, (8, 2))).convex_hull
        g = affinity.translate(affinity.rotate(g, rng.uniform(0, 180), origin=(0, 0)), *c)
        if g.geom_type == "Polygon" and g.area > 1 and all(g.distance(o) > 1.0 for o in obstacles):
            obstacles.append(g)
    land = shapely.union_all(obstacles + [harbor.exterior])
    poses = []
    while len(poses) < 2:
        p = rng.uniform([2, 2], [148, 98])
        if not any(o.covers(Point(p)) for o in obstacles) and land.distance(Point(p)) > half_width:
            poses.append((float(p[0]), float(p[1]), float(rng.uniform(-math.pi, math.pi))))
    return harbor, obstacles, poses[0], poses[1]


def segment_clearance(harbor: Polygon, obstacles, a, b) -> float:
    """Distance (m) from segment a-b to land (obstacles and harbor boundary); negative when it leaves the water."""
    seg = LineString([a, b])
    free = free_space_polygon(harbor, obstacles)
    if not free.buffer(1e-9).covers(seg):
        return -1.0
    return float(free.boundary.distance(seg))


# --------------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("max_edge", [None, 10.0, 3.0])
@pytest.mark.parametrize("scenario", [milliampere_harbor, clipper_harbor])
def test_triangles_cover_free_space_and_avoid_obstacles(scenario, max_edge):
    harbor, obstacles, *_ = scenario()
    free = free_space_polygon(harbor, obstacles)
    tris = triangulate(free, max_edge)
    polys = [Polygon(t) for t in tris]
    union = shapely.union_all(polys)
    assert abs(union.area - free.area) <= 1e-6 * free.area
    # no two triangles overlap: their areas add up to the union's
    assert abs(sum(p.area for p in polys) - free.area) <= 1e-6 * free.area
    for o in obstacles:
        assert union.intersection(o).area <= 1e-9 * free.area


def test_triangles_cover_random_free_spaces():
    rng = np.random.default_rng(11)
    for _ in range(10):
        harbor, obstacles, *_ = random_scenario(rng, 1.4)
        free = free_space_polygon(harbor, obstacles)
        polys = [Polygon(t) for t in triangulate(free)]
        assert abs(sum(p.area for p in polys) - free.area) <= 1e-6 * free.area
        assert abs(shapely.union_all(polys).area - free.area) <= 1e-6 * free.area
        obstacle_union = shapely.union_all(obstacles)
        assert sum(p.intersection(obstacle_union).area for p in polys) <= 1e-9 * free.area


def test_refinement_makes_more_triangles_with_bounded_edges():
    harbor, obstacles, *_ = milliampere_harbor()
    free = free_space_polygon(harbor, obstacles)
    coarse, fine = triangulate(free), triangulate(free, 10.0)
    assert len(fine) > len(coarse)
    boundary = free.boundary
    for t in fine:
        for a, b in ((t[0], t[1]), (t[1], t[2]), (t[2], t[0])):
            if boundary.buffer(1e-9).covers(LineString([a, b])):
                assert np.linalg.norm(b - a) <= 10.0 + 1e-9
    # segmentize's longest boundary piece goes from 30 m+ to <= 10 m: the worst triangle is no longer a sliver
    assert triangle_quality(fine)["min_angle_deg"] > triangle_quality(coarse)["min_angle_deg"]


def test_medial_axis_nodes_are_centroids_of_adjacent_triangles():
    harbor, obstacles, *_ = milliampere_harbor()
    free = free_space_polygon(harbor, obstacles)
    tris = triangulate(free)
    axis = medial_axis(tris)
    np.testing.assert_allclose(axis.nodes, tris.mean(axis=1))
    for k, (i, j) in enumerate(axis.edges):
        shared = Polygon(tris[i]).intersection(Polygon(tris[j]))
        assert shared.geom_type == "LineString" and shared.length > 0
        pl = axis.polyline(k)
        assert free.buffer(1e-9).covers(LineString(pl))
        assert axis.costs[k] == pytest.approx(LineString(pl).length)
    # every interior triangle edge appears once: edges = (3 n - boundary edges) / 2
    n_boundary = len(shapely.get_coordinates(free.boundary)) - len(shapely.get_parts(free.boundary))
    assert len(axis.edges) == (3 * len(tris) - n_boundary) // 2


@pytest.mark.parametrize("scenario", [milliampere_harbor, clipper_harbor])
@pytest.mark.parametrize("max_edge", [None, 8.0])
def test_medial_axis_connected_when_free_space_connected(scenario, max_edge):
    harbor, obstacles, *_ = scenario()
    free = free_space_polygon(harbor, obstacles)
    assert free.geom_type == "Polygon"
    labels = medial_axis(triangulate(free, max_edge)).components()
    assert labels.max() == 0


def test_wall_splits_harbor_into_components_and_no_path():
    harbor = box(0, 0, 100, 60)
    wall = box(48, -5, 52, 65)
    free = free_space_polygon(harbor, [wall])
    assert free.geom_type == "MultiPolygon" and len(free.geoms) == 2
    labels = medial_axis(triangulate(free)).components()
    assert labels.max() == 1
    plan = plan_roadmap(harbor, [wall], (10, 30, 0), (98.6, 30, math.pi / 2), MILLIAMPERE_HULL)
    assert plan.no_path
    assert "different parts" in plan.reason
    assert plan.waypoints.shape == (0, 2) and math.isinf(plan.path_cost)


def test_pose_inside_obstacle_is_no_path():
    harbor, obstacles, start, dock = milliampere_harbor()
    plan = plan_roadmap(harbor, obstacles, (35, 20, 0), dock, MILLIAMPERE_HULL)
    assert plan.no_path and "start" in plan.reason and "not in free water" in plan.reason


def test_hull_half_width_from_parameter_files():
    assert hull_half_width(load_vessel("milliampere")) == pytest.approx(1.4)
    assert hull_half_width(load_vessel("northern_clipper")) == pytest.approx(9.0)
    assert hull_half_width(CLIPPER_HULL) == pytest.approx(9.0)
    with pytest.raises(PlannerConfigError, match="hull"):
        hull_half_width([[0, 0], [1, 1]])


def test_bad_polygons_raise_config_errors():
    with pytest.raises(PlannerConfigError, match="harbor"):
        free_space_polygon([(0, 0), (10, 10), (10, 0), (0, 10)])  # bow-tie
    with pytest.raises(PlannerConfigError, match="obstacle 1"):
        free_space_polygon(box(0, 0, 10, 10), [box(1, 1, 2, 2), [(0, 0), (1, 1)]])
    with pytest.raises(PlannerConfigError, match="max_edge"):
        triangulate(box(0, 0, 1, 1), max_edge=0.0)


def test_segment_checker_inflation_and_pose_exemption():
    free = free_space_polygon(box(0, 0, 100, 60), [box(40, 20, 60, 40)])
    dock = np.array([98.6, 30.0])
    checker = SegmentChecker(free, exempt_points=[dock])
    # passes the obstacle at 2 m: clear at 1.4, blocked at 2.5
    assert not checker.blocked([10, 18], [90, 18], 1.4)[0]
    assert checker.blocked([10, 18], [90, 18], 2.5)[0]
    assert checker.blocked([10, 30], [90, 30], 0.0)[0]  # through the obstacle
    # the dock sits 1.4 m from the quay: leaving it is allowed even at 3 m, running closer to the quay is not
    assert not checker.blocked(dock, [80, 50], 3.0)[0]
    assert checker.blocked(dock, [99.5, 50], 3.0)[0]
    assert checker.blocked([98.6, 10], [80, 50], 3.0)[0]  # same place but not the exempt pose
    # along the quay at the dock's own clearance: fine within the exempt radius (2 r = 6 m), blocked beyond
    assert not checker.blocked(dock, [98.6, 35.5], 3.0)[0]
    assert checker.blocked(dock, [98.6, 50], 3.0)[0]
    assert not SegmentChecker(free, [dock], exempt_radius=25.0).blocked(dock, [98.6, 50], 3.0)[0]


def test_reduce_waypoints_collinear_and_around_obstacle():
    free = free_space_polygon(box(0, 0, 100, 60), [box(40, 20, 60, 40)])
    checker = SegmentChecker(free)
    straight = np.column_stack([np.linspace(5, 95, 10), np.full(10, 10.0)])
    np.testing.assert_array_equal(reduce_waypoints(straight, checker, 1.4), straight[[0, -1]])
    around = np.array([[10, 30], [30, 45], [50, 50], [70, 45], [90, 30]], dtype=float)
    red = reduce_waypoints(around, checker, 1.4)
    assert len(red) < len(around) and np.array_equal(red[0], around[0]) and np.array_equal(red[-1], around[-1])
    for a, b in zip(red[:-1], red[1:]):
        assert not checker.blocked(a, b, 1.4)[0]
    # a path through the obstacle cannot be reduced at all
    assert reduce_waypoints(np.array([[10, 30.0], [50, 30], [90, 30]]), checker, 0.0) is None


def _check_reduced_path(harbor, obstacles, start, dock, plan):
    """Reduced segments keep the used inflation and stay in the water.

    Near a pose closer to land than the inflation (a moored dock) a segment needs only that pose's clearance,
    and the full inflation again beyond ``plan.pose_radius`` of it.
    """
    free = free_space_polygon(harbor, obstacles)
    land = free.boundary
    pose_clear = {tuple(np.asarray(p[:2], float)): land.distance(Point(p[:2])) for p in (start, dock)}
    w = plan.waypoints
    r = plan.inflation
    np.testing.assert_array_equal(w[0], np.asarray(start[:2], float))
    np.testing.assert_array_equal(w[-1], np.asarray(dock[:2], float))
    for a, b in zip(w[:-1], w[1:]):
        need, t0, t1 = r, 0.0, 1.0
        length = float(np.linalg.norm(b - a))
        for p, at_start in ((tuple(a), True), (tuple(b), False)):
            c = pose_clear.get(p)
            if c is not None and c * (1 - 1e-6) < r:
                need = min(need, c * (1 - 1e-6))
                if at_start:
                    t0 = max(t0, plan.pose_radius / length)
                else:
                    t1 = min(t1, 1 - plan.pose_radius / length)
        assert segment_clearance(harbor, obstacles, a, b) >= need - 1e-9, (a, b, need)
        if t0 < t1 and need < r:
            assert segment_clearance(harbor, obstacles, a + t0 * (b - a), a + t1 * (b - a)) >= r - 1e-9, (a, b)
        for o in obstacles:
            assert not LineString([a, b]).crosses(o) and not o.contains(LineString([a, b]))


def _length(p: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def test_random_scenarios_reduced_path_keeps_inflation_and_is_shorter():
    rng = np.random.default_rng(20261213)
    n_ok = 0
    for _ in range(25):
        harbor, obstacles, start, dock = random_scenario(rng, 1.4)
        plan = plan_roadmap(harbor, obstacles, start, dock, MILLIAMPERE_HULL, margin=0.3)
        if plan.no_path:
            continue
        n_ok += 1
        assert plan.full_inflation == pytest.approx(1.7)
        _check_reduced_path(harbor, obstacles, start, dock, plan)
        assert _length(plan.waypoints) <= _length(plan.path) + 1e-9
        assert _length(plan.path) == pytest.approx(plan.path_cost)
        assert len(plan.waypoints) <= len(plan.path)
        # every A* path segment lies in the water (medial-axis edges are routed inside their triangles)
        free = free_space_polygon(harbor, obstacles).buffer(1e-9)
        assert free.covers(LineString(plan.path))
    assert n_ok >= 20


def test_scenarios_keep_full_inflation():
    for scenario, hull, half in ((milliampere_harbor, MILLIAMPERE_HULL, 1.4), (clipper_harbor, CLIPPER_HULL, 9.0)):
        harbor, obstacles, start, dock = scenario()
        plan = plan_roadmap(harbor, obstacles, start, dock, hull)
        assert not plan.no_path and plan.hull_aware and plan.warnings == ()
        assert plan.inflation == pytest.approx(half)
        _check_reduced_path(harbor, obstacles, start, dock, plan)


def test_narrow_gap_falls_back_to_smaller_inflation():
    """A 2 m gap is the only way through for a 2.8 m wide hull: the test steps the inflation down and says so."""
    harbor = box(0, 0, 100, 60)
    obstacles = [box(48, -1, 52, 29), box(48, 31, 52, 61)]
    start, dock = (10.0, 30.0, 0.0), (98.6, 30.0, math.pi / 2)
    plan = plan_roadmap(harbor, obstacles, start, dock, MILLIAMPERE_HULL)
    assert not plan.no_path
    assert not plan.hull_aware
    assert plan.inflation < plan.full_inflation == pytest.approx(1.4)
    assert any(plan.inflation == pytest.approx(1.4 * f) for f in (0.75, 0.5, 0.25, 0.0))
    assert any("narrow passage" in w for w in plan.warnings)
    _check_reduced_path(harbor, obstacles, start, dock, plan)


def test_hull_aware_astar_avoids_a_gap_narrower_than_the_hull():
    harbor = box(0, 0, 100, 60)
    obstacles = [box(48, -1, 52, 10), box(48, 12, 52, 40), box(48, 55, 52, 61)]  # 2 m gap low, 15 m gap high
    start, dock = (10.0, 11.0, 0.0), (90.0, 11.0, 0.0)
    aware = plan_roadmap(harbor, obstacles, start, dock, MILLIAMPERE_HULL)
    assert aware.hull_aware and aware.inflation == pytest.approx(1.4) and aware.warnings == ()
    assert np.max(aware.waypoints[:, 1]) > 40  # went through the wide gap
    _check_reduced_path(harbor, obstacles, start, dock, aware)
    blind = plan_roadmap(harbor, obstacles, start, dock, MILLIAMPERE_HULL, hull_aware=False)
    assert blind.inflation < 1.4 and blind.path_cost < aware.path_cost  # the thesis's hull-blind shortest route


def test_local_optimum_geometry_obstacle_in_front_of_quay():
    """Thesis 4.4.3: an obstacle right in front of the dock; the path must round it and keep the hull clear."""
    harbor = box(0, 0, 100, 60)
    obstacles = [box(82, 24, 92, 36), box(40, 25, 50, 35)]
    start, dock = (10.0, 30.0, 0.0), (98.6, 30.0, math.pi / 2)
    plan = plan_roadmap(harbor, obstacles, start, dock, MILLIAMPERE_HULL, margin=0.5)
    assert not plan.no_path and plan.inflation == pytest.approx(1.9)
    _check_reduced_path(harbor, obstacles, start, dock, plan)
    # the whole route keeps the full inflation from the obstacle in front of the quay (the dock is 6.6 m from it)
    assert LineString(plan.waypoints).distance(obstacles[0]) >= 1.9 - 1e-9


def test_route_reports_pose_that_cannot_reach_the_graph():
    free = free_space_polygon(box(0, 0, 10, 10))
    axis = medial_axis(triangulate(free))
    res = route(free, axis, (5, 5), (20, 5), 0.5)
    assert isinstance(res, str) and "dock" in res


def test_as_polygon_accepts_config_like_objects():
    class Obs:
        polygon = ((0, 0), (1, 0), (1, 1), (0, 1))

    assert coerce_polygon(Obs()).area == pytest.approx(1.0)


def test_triangle_quality_equilateral():
    t = np.array([[[0, 0], [1, 0], [0.5, math.sqrt(3) / 2]]])
    q = triangle_quality(t)
    assert q["count"] == 1
    assert q["min_angle_deg"] == pytest.approx(60.0)
    assert q["max_aspect"] == pytest.approx(1.0)
