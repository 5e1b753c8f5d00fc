"""Method A and its OCP margin: the route keeps only overlaps the hull fits in with the margin to spare, and on the
dock leg the margin gives way where the dock pose needs it (``admit_pose``), nowhere else."""
from pathlib import Path

import numpy as np
import pytest

from fmus.params import load_vessel
from messages.scenario import load_scenario
from planner.errors import PlannerConfigError
from planner.method_a.decomposition import decompose
from planner.method_a.method import MethodA, MethodASettings, _fit_first, waypoint_goals
from planner.method_a.route import plan_region_path
from planner.ocp.models import planning_model

from planner.geometry.polygons import hull_at_pose
from planner.method_a.method import admit_pose
from planner.ocp.problem import polygon_halfspaces

HULL = np.array([[2.5, 0.0], [1.5, 1.0], [-2.5, 1.0], [-2.5, -1.0], [1.5, -1.0]])
SQUARE = np.array([[0.0, 0.0], [20.0, 0.0], [20.0, 20.0], [0.0, 20.0]])


def test_rows_the_dock_pose_fits_keep_their_offset_exactly():
    A, b = polygon_halfspaces(SQUARE)
    out = admit_pose(A, b, HULL, [10.0, 10.0, 0.3], margin=0.5)
    assert np.array_equal(out, b)


def test_a_dock_closer_to_an_edge_than_the_margin_gets_exactly_the_room_it_needs():
    A, b = polygon_halfspaces(SQUARE)
    pose = np.array([10.0, 1.4, 0.0])  # the hull's side 0.4 m off the edge y = 0; margin 1 m
    out = admit_pose(A, b, HULL, pose, margin=1.0)
    changed = out != b
    assert changed.sum() == 1
    pts = hull_at_pose(HULL, pose)
    # with the margin applied, the hull at the dock pose just fits, on every row
    assert np.all(A @ pts.T <= (out - 1.0)[:, None] + 1e-12)
    assert np.isclose(np.max(A[changed] @ pts.T), out[changed][0] - 1.0)
    # and the room is only what the pose needs: 0.6 m on that row
    assert np.isclose(out[changed][0] - b[changed][0], 0.6)


def _rect(x0, y0, x1, y1):
    return [[x0, y0], [x1, y0], [x1, y1], [x0, y1]]


HARBOR = [[0, 0], [450, 0], [450, 250], [0, 250]]
WALL = [_rect(200, -5, 240, 50), _rect(200, 62, 240, 120), _rect(200, 132, 240, 190), _rect(200, 202, 240, 255)]


def test_a_route_needs_overlaps_that_hold_the_hull_with_the_fit_margin():
    """12 m gaps and a 2.8 m beam: 4.6 m to spare on each side. A fit margin below that keeps the gaps, above it
    drops them, and the dropped overlaps say with how much to spare the hull did not fit."""
    hull = load_vessel("milliampere").hull
    dec = decompose(HARBOR, WALL)
    start, dock = [400.0, 125.0, np.pi], [12.0, 60.0, np.pi / 2]
    loose = plan_region_path(HARBOR, WALL, hull, start, dock, decomposition=dec, fit_margin=4.5)
    assert not loose.no_path
    tight = plan_region_path(HARBOR, WALL, hull, start, dock, decomposition=dec, fit_margin=4.7)
    assert tight.no_path
    assert any("with 4.70 m to spare" in o.dropped for o in tight.overlaps)


def test_a_goal_in_an_overlap_too_tight_for_the_margin_takes_the_largest_margin_that_fits():
    """A 10 x 6 m overlap and the 5 x 2.8 m hull: 1.6 m to spare at most (along the long side). Asked for 3 m with a
    floor of 0.1 m, the fit finds that 1.6 m (to the bisection's 0.01 m); with the floor above 1.6 m, none."""
    from types import SimpleNamespace

    from planner.method_a.method import _fit, _fit_first
    from planner.ocp.problem import polygon_halfspaces

    hull = load_vessel("milliampere").hull
    box = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 6.0], [0.0, 6.0]])
    A, b = polygon_halfspaces(box)
    o = SimpleNamespace(vertices=box, A=A, b=b)
    assert _fit(hull, o, 0.0, 3.0, 5.0) is None
    psi, feasible, shrunk = _fit_first(hull, o, 0.0, (3.0, 0.1), 5.0)
    reach = np.max(A @ hull_at_pose(hull, [0.0, 0.0, psi]).T, axis=1)  # each edge's reach of the hull about its CO
    margin = float(np.max(b - reach - shrunk))  # what the fit kept to spare (shrunk = b - reach - margin)
    extent = np.ptp(hull, axis=0)
    best = min((10.0 - extent[0]) / 2, (6.0 - extent[1]) / 2)
    assert best - 0.011 <= margin <= best + 1e-9
    # every position of the feasible set keeps that margin on every edge
    for p in feasible:
        assert np.min(b[:, None] - A @ hull_at_pose(hull, [*p, psi]).T) >= margin - 1e-9
    assert _fit_first(hull, o, 0.0, (3.0, best + 0.05), 5.0) is None


def test_a_route_leaves_room_about_the_goal_for_the_switch_the_partial_map_s_3_m_gap():
    """``milliampere_partial_map`` once the hidden obstacle is seen: between it and the west block a 3 m gap holds
    the 2.8 m hull with exactly the 0.1 m switching margin, at one heading and one lateral position. With the
    switching margin alone the route took it, and the goal there had no room and fell back to the overlap's
    centroid, 25 m past the gap's mouth (the vessel looped round to it and aligned for 140 s). With
    ``route_room_m`` on top the route goes round the west block, through the 10 m lane, and every goal has room."""
    sc = load_scenario(Path(__file__).resolve().parents[2] / "scenarios" / "milliampere_partial_map.toml")
    model = planning_model("milliampere")
    method = MethodA.from_scenario(sc, model)
    assert method.fit_margin == pytest.approx(method.options.switch_margin_m + method.options.route_room_m)
    harbor = np.asarray(sc.harbor.polygon, dtype=float)
    static = [np.asarray(o.polygon, dtype=float) for o in sc.obstacles if o.kind != "moving"]
    seen_at = [88.9, 34.9, 3.16]  # where the sensor reveals the hidden block (t = 29 s)
    dec = decompose(harbor, static)

    def route(fit):
        r = plan_region_path(harbor, static, model.hull, seen_at, sc.dock.pose, decomposition=dec,
                             cost=method.options.cost, fit_margin=fit)
        assert not r.no_path
        goals = waypoint_goals(r, method.settings.margin_m + method.options.switch_margin_m,
                               method.options.resolved_goal_point, floor=fit)
        return r, np.asarray(goals)

    fit = method.fit_margin

    def holds(overlap) -> bool:  # the hull fits in it with the fit margin, at some heading
        return _fit_first(model.hull, overlap, np.pi, (fit, fit), 1.0) is not None

    tight, tight_goals = route(method.options.switch_margin_m)
    assert all(25.0 < g[1] < 28.0 for g in tight_goals[:-1])  # the gap's strip
    assert not holds(tight.overlaps[tight.path_overlaps[0]])
    assert np.allclose(tight_goals[0][:2], tight.waypoints[0][:2])  # no room: the plain waypoint, the centroid
    assert tight_goals[0][0] > 90.0  # 25 m north of the blocks (x = 60..70)

    room, goals = route(fit)
    for g in goals[:-1]:
        assert not 25.0 < g[1] < 28.0 and not 42.0 < g[1] < 45.0  # neither 3 m gap
        assert 60.0 <= g[0] <= 75.0 or g[1] < 10.0  # at the mouth of the 10 m lane, or in it
    assert all(holds(room.overlaps[k]) for k in room.path_overlaps)
    with pytest.raises(PlannerConfigError, match="route_room_m"):
        MethodASettings(route_room_m=-0.1)
