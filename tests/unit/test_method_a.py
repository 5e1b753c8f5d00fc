"""planner.method_a.route: region graph, eq. 3.2.19 weights, A* route, waypoints, the switching rule (thesis 3.2.7)."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from shapely.geometry import Polygon

from fmus.params import load_vessel
from planner.geometry.polygons import GeometryError, hull_at_pose, hull_fit_headings, points_in_halfspaces, rotation
from planner.geometry.search import astar
from planner.method_a.decomposition import decompose
from planner.method_a.route import (
    PathCost,
    RegionPlan,
    active_waypoint,
    overlap_weights,
    plan_region_path,
    region_overlaps,
)

MILLIAMPERE = load_vessel("milliampere").hull
CLIPPER = load_vessel("northern_clipper").hull


def square(cx, cy, side, angle=0.0):
    h = side / 2
    v = np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    return v @ rotation(angle).T + [cx, cy]


def rect(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=float)


MA_HARBOR = [[0, 0], [100, 0], [100, 60], [0, 60]]
MA_START, MA_DOCK = [90.0, 30.0, math.pi], [4.0, 30.0, math.pi]
CLIPPER_HARBOR = [[0, 0], [450, 0], [450, 250], [0, 250]]
CLIPPER_START, CLIPPER_DOCK = [400.0, 125.0, math.pi], [12.0, 60.0, math.pi / 2]
# Thesis 4.4.1: a row of blocks across the harbor with 12 m gaps: wide enough for milliAmpere (2.8 m beam),
# too narrow for the Northern Clipper (18 m beam).
GAPPED_WALL = [rect(200, -5, 240, 50), rect(200, 62, 240, 120), rect(200, 132, 240, 190), rect(200, 202, 240, 255)]

SCENARIOS = {
    "thesis-4.2": (
        MA_HARBOR, [square(50, 12, 10), square(42, 30, 10), square(55, 47, 10)], MILLIAMPERE, MA_START, MA_DOCK
    ),
    "squares-at-angles": (MA_HARBOR, [square(50, 12, 10, 0.5), square(42, 30, 10, 0.2), square(55, 47, 10, -0.7)],
                          MILLIAMPERE, MA_START, MA_DOCK),
    "clipper-4.1": (CLIPPER_HARBOR, [square(220, 125, 40), square(150, 50, 40), square(300, 200, 40, 0.3)],
                    CLIPPER, CLIPPER_START, CLIPPER_DOCK),
    "gapped-wall-milliampere": (CLIPPER_HARBOR, GAPPED_WALL, MILLIAMPERE, CLIPPER_START, CLIPPER_DOCK),
}


@pytest.fixture(scope="module", params=sorted(SCENARIOS))
def plan(request) -> RegionPlan:
    harbor, obstacles, hull, start, dock = SCENARIOS[request.param]
    return plan_region_path(harbor, obstacles, hull, start, dock)


def route_cost(plan: RegionPlan, path, cost: PathCost | None = None) -> float:
    """Cost of a region path under the plan's cost model, computed from scratch."""
    dw, wp, ov = (cost or plan.cost_model).resolved(float(np.ptp(plan.hull[:, 0])))
    by_pair = {frozenset(o.regions): o for o in plan.overlaps if o.kept}
    pts, total = [plan.eta0[:2]], 0.0
    for a, b in zip(path, path[1:]):
        o = by_pair[frozenset((a, b))]
        pts.append(o.centroid)
        total += wp + ov * (1.0 - o.weight)
    pts.append(plan.eta_d[:2])
    return total + dw * sum(float(np.hypot(*(q - p))) for p, q in zip(pts, pts[1:]))


def brute_force_best(plan: RegionPlan, cost: PathCost | None = None) -> float:
    """Minimum route cost over every simple region path from a start region to a dock region (DFS)."""
    dw, wp, ov = (cost or plan.cost_model).resolved(float(np.ptp(plan.hull[:, 0])))
    adj: dict[int, list] = {}
    for o in plan.overlaps:
        if o.kept:
            i, j = o.regions
            adj.setdefault(i, []).append((j, o))
            adj.setdefault(j, []).append((i, o))
    goals, pd = set(plan.goal_regions), plan.eta_d[:2]
    best = math.inf

    def dfs(region, visited, here, acc):
        nonlocal best
        if acc >= best:
            return  # costs are non-negative: this branch cannot improve
        if region in goals:
            best = min(best, acc + dw * float(np.hypot(*(pd - here))))
        for nxt, o in adj.get(region, ()):
            if nxt not in visited:
                step = dw * float(np.hypot(*(o.centroid - here))) + wp + ov * (1.0 - o.weight)
                dfs(nxt, visited | {nxt}, o.centroid, acc + step)

    for s in plan.start_regions:
        dfs(s, {s}, plan.eta0[:2], 0.0)
    return best


# --- eq. 3.2.19 and the cost model --------------------------------------------------------------------------


def test_overlap_weights_eq_3_2_19():
    w = overlap_weights([100.0, 50.0, 1.0], hull_area=10.0, eps=1e-6)
    expected = [1 - 0.03 / (1 + 1e-6), 1 - 0.03 / (0.5 + 1e-6), 1 - 0.03 / (0.01 + 1e-6)]
    np.testing.assert_allclose(w, expected)
    assert w[2] < 0  # overlap too small compared with the hull: dropped as an edge
    assert overlap_weights([], 1.0).size == 0


def test_path_cost_validation_and_hop_count():
    with pytest.raises(ValueError, match="waypoint_penalty_m"):
        PathCost(waypoint_penalty_m=-1.0)
    with pytest.raises(ValueError, match="distance_weight"):
        PathCost(distance_weight=math.nan)
    assert PathCost.hop_count().resolved(5.0) == (0.0, 1.0, 0.0)
    assert PathCost().resolved(76.2) == (1.0, 76.2, 76.2)


# --- A* ------------------------------------------------------------------------------------------------------


def _simple_path_min(edges, n, start, goal):
    best = math.inf
    for k in range(n - 1):
        for mid in itertools.permutations([v for v in range(n) if v not in (start, goal)], k):
            path = (start, *mid, goal)
            try:
                best = min(best, sum(edges[(a, b)] for a, b in zip(path, path[1:])))
            except KeyError:
                continue
    return best


@pytest.mark.parametrize("seed", range(40))
def test_astar_matches_exhaustive_search_on_random_graphs(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 8))
    pts = rng.uniform(0, 10, size=(n, 2))
    edges = {}
    for a in range(n):
        for b in range(n):
            if a != b and rng.random() < 0.45:
                straight = float(np.hypot(*(pts[a] - pts[b])))
                edges[(a, b)] = straight * (1.0 + rng.random()) if seed % 2 else float(rng.integers(0, 4))
    nbrs = {v: [(b, c) for (a, b), c in edges.items() if a == v] for v in range(n)}
    expected = _simple_path_min(edges, n, 0, n - 1)
    heur = (lambda v: float(np.hypot(*(pts[v] - pts[n - 1])))) if seed % 2 else (lambda v: 0.0)
    found = astar(nbrs, 0, n - 1, heur)
    if math.isinf(expected):
        assert found is None
    else:
        path, cost = found
        assert cost == pytest.approx(expected)
        assert path[0] == 0 and path[-1] == n - 1
        assert sum(edges[(a, b)] for a, b in zip(path, path[1:])) == pytest.approx(cost)


def test_route_is_optimal_against_exhaustive_region_paths(plan):
    assert not plan.no_path, plan.reason
    assert plan.cost == pytest.approx(route_cost(plan, plan.path))
    assert plan.cost == pytest.approx(brute_force_best(plan), rel=1e-12)


@pytest.mark.parametrize("name", ["thesis-4.2", "squares-at-angles"])
def test_hop_count_route_is_optimal_too(name):
    harbor, obstacles, hull, start, dock = SCENARIOS[name]
    hop = plan_region_path(harbor, obstacles, hull, start, dock, cost=PathCost.hop_count())
    assert hop.cost == pytest.approx(len(hop.path) - 1)
    assert hop.cost == pytest.approx(brute_force_best(hop, PathCost.hop_count()))
    default = plan_region_path(harbor, obstacles, hull, start, dock, decomposition=hop.decomposition)
    assert len(hop.path) <= len(default.path)


# --- graph, waypoints, region constraints --------------------------------------------------------------------


def test_graph_neighbours_overlap_and_kept_overlaps_fit_the_hull(plan):
    regions = plan.regions
    assert len(plan.edges) == len(plan.edge_weights) > 0
    for o in plan.overlaps:
        i, j = o.regions
        inter = regions[i].polygon.intersection(regions[j].polygon)
        assert inter.area == pytest.approx(o.area, rel=1e-9, abs=1e-9) and o.area > 0
        assert np.all(points_in_halfspaces(regions[i].A, regions[i].b, o.vertices, 1e-7))
        assert np.all(points_in_halfspaces(regions[j].A, regions[j].b, o.vertices, 1e-7))
        if o.kept:
            assert o.weight >= 0 and hull_fit_headings(plan.hull, o.A, o.b).any()
        else:
            assert o.dropped and (o.weight < 0 or not o.hull_fits)


def test_waypoints_sit_in_their_overlaps_with_heading_of_travel(plan):
    wps, path = plan.waypoints, plan.path
    assert wps.shape == (len(path), 3) and len(plan.path_overlaps) == len(path) - 1
    np.testing.assert_allclose(wps[-1], plan.eta_d)
    for j, k in enumerate(plan.path_overlaps):
        o = plan.overlaps[k]
        assert set(o.regions) == {path[j], path[j + 1]} and o.kept
        np.testing.assert_allclose(wps[j, :2], o.centroid)
        assert points_in_halfspaces(o.A, o.b, wps[j, :2], 1e-9)
        d = wps[j + 1, :2] - wps[j, :2]
        assert math.isclose(math.remainder(wps[j, 2] - math.atan2(d[1], d[0]), 2 * math.pi), 0.0, abs_tol=1e-12)


def test_each_waypoint_region_holds_where_the_vessel_comes_from_and_the_waypoint(plan):
    """Eq. 3.2.25: the OCP towards waypoint j constrains the hull to region path[j]."""
    assert plan.waypoint_regions == plan.path
    halfspaces = plan.waypoint_halfspaces
    assert len(halfspaces) == len(plan.waypoints) == len(plan.waypoint_polygons)
    A0, b0 = halfspaces[0]
    assert np.all(points_in_halfspaces(A0, b0, hull_at_pose(plan.hull, plan.eta0), 1e-6))  # start hull
    Ad, bd = halfspaces[-1]
    assert np.all(points_in_halfspaces(Ad, bd, hull_at_pose(plan.hull, plan.eta_d), 1e-6))  # dock hull
    for j, (A, b) in enumerate(halfspaces):
        assert points_in_halfspaces(A, b, plan.waypoints[j, :2], 1e-9)
        if j > 0:  # the overlap where the switch to waypoint j happens lies in region j
            assert np.all(points_in_halfspaces(A, b, plan.overlaps[plan.path_overlaps[j - 1]].vertices, 1e-7))


def test_recorder_arrays(plan):
    assert len(plan.region_vertex_lists) == len(plan.regions)
    assert len(plan.overlap_vertex_lists) == len(plan.edges)
    segs = plan.edge_segments
    assert segs.ndim == 3 and segs.shape[1:] == (2, 2) and len(segs) > 0
    assert plan.route_points.shape == (len(plan.waypoints) + 1, 2)


# --- no path -------------------------------------------------------------------------------------------------


def test_wall_across_the_harbor_gives_no_path_without_raising():
    wall = [rect(200, -5, 240, 130), rect(200, 125, 240, 255)]
    plan = plan_region_path(CLIPPER_HARBOR, wall, MILLIAMPERE, CLIPPER_START, CLIPPER_DOCK)
    assert plan.no_path and "separate pieces" in plan.reason
    assert plan.path == () and plan.waypoints.shape == (0, 3) and math.isinf(plan.cost)
    assert active_waypoint(plan, [0.0, 0.0], 0) == 0


def test_start_inside_an_obstacle_gives_no_path():
    harbor, obstacles, hull, _, dock = SCENARIOS["thesis-4.2"]
    plan = plan_region_path(harbor, obstacles, hull, [42.0, 30.0, 0.0], dock)
    assert plan.no_path and "start pose" in plan.reason


def test_narrow_gaps_drop_the_edges_for_a_large_hull_only():
    """Thesis 4.4.1: overlaps too narrow for the hull are dropped; the small hull still gets through."""
    dec = decompose(CLIPPER_HARBOR, GAPPED_WALL)
    big = plan_region_path(CLIPPER_HARBOR, GAPPED_WALL, CLIPPER, CLIPPER_START, CLIPPER_DOCK, decomposition=dec)
    assert big.no_path and "dropped" in big.reason
    assert big.overlaps and not any(o.kept for o in big.overlaps)
    # Eq. 3.2.19 alone would keep some of these 12 m wide overlaps: the hull-fit test is what drops them.
    assert any(o.weight >= 0 and not o.hull_fits for o in big.overlaps)
    small = plan_region_path(CLIPPER_HARBOR, GAPPED_WALL, MILLIAMPERE, CLIPPER_START, CLIPPER_DOCK, decomposition=dec)
    assert not small.no_path and len(small.path) >= 2
    gaps = [Polygon(rect(200, y0, 240, y1)) for y0, y1 in ((50, 62), (120, 132), (190, 202))]
    assert any(small.regions[r].polygon.intersection(g).area > 0 for r in small.path for g in gaps)


def test_non_convex_hull_is_rejected():
    harbor, obstacles, _, start, dock = SCENARIOS["thesis-4.2"]
    with pytest.raises(GeometryError, match="convex"):
        plan_region_path(harbor, obstacles, [[2, 0], [0, 1], [0.5, 0], [0, -1]], start, dock)


def test_overlaps_without_regions_are_empty():
    assert region_overlaps([], MILLIAMPERE) == ()


# --- waypoint switching (thesis 3.2.7) -----------------------------------------------------------------------


def test_switching_rule_on_positions_poses_and_hulls():
    harbor, obstacles, hull, start, dock = SCENARIOS["thesis-4.2"]
    plan = plan_region_path(harbor, obstacles, hull, start, dock)
    assert len(plan.waypoints) >= 2
    first = plan.overlaps[plan.path_overlaps[0]]
    assert active_waypoint(plan, plan.eta0[:2], 0) == 0
    assert active_waypoint(plan, plan.waypoints[0, :2], 0) >= 1  # inside the overlap holding waypoint 0
    pose = plan.waypoints[0]
    inside = bool(np.all(points_in_halfspaces(first.A, first.b, hull_at_pose(hull, pose), 1e-6)))
    assert (active_waypoint(plan, pose, 0) >= 1) is inside
    assert (active_waypoint(plan, hull_at_pose(hull, pose), 0) >= 1) is inside
    last = len(plan.waypoints) - 1
    assert active_waypoint(plan, plan.eta_d[:2], last) == last  # the dock is never left
    assert active_waypoint(plan, plan.eta0[:2], last) == last  # never switches back
    with pytest.raises(ValueError):
        active_waypoint(plan, [1.0, 2.0, 3.0, 4.0], 0)
    with pytest.raises(ValueError):
        active_waypoint(plan, [1.0, 2.0], -1)


def test_switching_along_the_route_keeps_the_vessel_in_its_constraint_region(plan):
    """Walk the start -> waypoints -> dock polyline: the index only grows, ends at the dock, and the current
    position always lies in the region that constrains the current waypoint's OCP."""
    pts = plan.route_points
    idx, seen = 0, []
    for a, b in zip(pts[:-1], pts[1:]):
        for t in np.linspace(0.0, 1.0, 200):
            p = a + t * (b - a)
            idx = active_waypoint(plan, p, idx)
            seen.append(idx)
            A, b_ = plan.waypoint_halfspaces[idx]
            assert points_in_halfspaces(A, b_, p, 1e-6)
    assert seen == sorted(seen) and seen[-1] == len(plan.waypoints) - 1
