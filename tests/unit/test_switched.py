"""planner.method_a.method: method A's switched OCP, offline (no processes): closed loop with the DP controller on the
milliAmpere simulation model, open-loop segments on the Northern Clipper, no path, map changes, recording."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from shapely.geometry import Polygon

from controller.dp import DPController
from controller.reference import PoseReference, TrajectoryReference
from fmus.milliampere import MilliAmpereModel as MilliAmperePlant
from fmus.northern_clipper import NorthernClipperModel as ClipperPlant
from fmus.params import load_vessel
from messages.scenario import load_scenario
from planner.geometry.polygons import Clearance, hull_at_pose, points_in_halfspaces
from planner.method_a.method import MethodA, MethodASettings, default_margin, waypoint_goals
from planner.ocp.models import planning_model
from planner.ocp.problem import OCPSettings
from planner.registry import make_method
from planner.world import Obstacle, World

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
MILLI = SCENARIOS / "milliampere_obstacles_closed_loop.toml"
CLIPPER = SCENARIOS / "clipper_obstacles_open_loop.toml"
NARROW = SCENARIOS / "limitation_narrow_overlap.toml"


def world_of(sc, obstacles=None, version=0) -> World:
    obs = sc.obstacles if obstacles is None else obstacles
    return World(harbor=np.asarray(sc.harbor.polygon, dtype=float), dock=np.asarray(sc.dock.pose, dtype=float),
                 obstacles=tuple(Obstacle(i, np.asarray(o.polygon, dtype=float)) for i, o in enumerate(obs)),
                 version=version)


def start_state(sc, model) -> np.ndarray:
    x = np.zeros(model.nx)
    x[0:3], x[3:6] = sc.start.pose, sc.start.velocity
    return x


def clearance_of(sc, etas) -> np.ndarray:
    """Signed clearance (m) of the simulated hull against the harbor edge and every obstacle."""
    hull = load_vessel(sc.vessel.model).hull
    obstacles = [np.asarray(o.polygon, dtype=float) for o in sc.obstacles]
    return Clearance.from_map(np.asarray(sc.harbor.polygon, dtype=float), obstacles)(hull, etas)


def replay_command(plan, t: float, held_alpha) -> np.ndarray:
    """The command the controller replays open loop at time t (controller/process.py ``_replay``)."""
    i = int(np.searchsorted(plan.t, t + 1e-9, side="right")) - 1
    if 0 <= i < len(plan.commands):
        return np.asarray(plan.commands[i], dtype=float)
    cmd = np.zeros(plan.commands.shape[1])
    cmd[3:5] = held_alpha
    return cmd


# -- closed loop: milliAmpere, DP, thesis 4.2.1 --------------------------------------------------------------

@dataclasses.dataclass
class ClosedLoop:
    sc: object
    method: MethodA
    t: np.ndarray
    x: np.ndarray
    docked_at: float | None
    outcomes: list
    times: list


@pytest.fixture(scope="module")
def closed_loop() -> ClosedLoop:
    """The milliAmpere obstacle scenario in plain Python: plan every period_s, DP at 10 Hz on the plant model."""
    sc = load_scenario(MILLI)
    p = load_vessel(sc.vessel.model)
    model = planning_model(sc.vessel.model)
    method = make_method(sc, model)
    world = world_of(sc)
    plant = MilliAmperePlant(p)
    dt = sc.run.step_s
    ctrl = DPController(p, dt=dt)
    x = start_state(sc, model)
    ref = PoseReference(sc.start.pose)
    dock = np.asarray(sc.dock.pose)
    half_length = float(np.ptp(p.hull[:, 0])) / 2
    ts, xs, outcomes, times = [], [], [], []
    held, docked_at = 0.0, None
    for k in range(sc.max_steps):
        t = k * dt
        if k % sc.steps_per_plan == 0:
            out = method.plan(t, x, world)
            outcomes.append(out)
            times.append(t)
            if out.result.success:  # a failed solve keeps the previous plan, as planner.process does
                r = out.result
                ref = TrajectoryReference.from_arrays(r.t, r.eta, r.nu, tau_ff=r.tau)
        o = ctrl.step(x[:3], x[3:], ref.at(t))
        x = plant.advance(x, [o.commands[n] for n in p.commands], dt)
        ts.append(t + dt)
        xs.append(x.copy())
        at_rest = math.hypot(x[3], x[4]) < sc.dock.speed_tolerance and abs(x[5]) * half_length < sc.dock.speed_tolerance
        close = (math.hypot(x[0] - dock[0], x[1] - dock[1]) < sc.dock.position_tolerance_m
                 and abs(math.remainder(x[2] - dock[2], 2 * math.pi)) < math.radians(sc.dock.heading_tolerance_deg))
        held = held + dt if (close and at_rest) else 0.0
        if held >= sc.dock.hold_s - 1e-9:
            docked_at = t + dt - sc.dock.hold_s
            break
    return ClosedLoop(sc, method, np.array(ts), np.array(xs), docked_at, outcomes, times)


@pytest.mark.slow
def test_closed_loop_docks_past_the_obstacles(closed_loop):
    c = closed_loop
    assert c.docked_at is not None, f"not docked within {c.sc.run.max_time_s} s; final state {c.x[-1].round(2)}"
    assert c.docked_at < 300.0  # thesis 4.2.1: ~280 s
    final = c.x[-1]
    assert math.hypot(*(final[:2] - np.asarray(c.sc.dock.pose[:2]))) < 0.5
    assert abs(math.degrees(math.remainder(final[2] - c.sc.dock.pose[2], 2 * math.pi))) < 5.0


@pytest.mark.slow
def test_closed_loop_hull_stays_in_the_water_and_off_the_obstacles(closed_loop):
    c = closed_loop
    clear = clearance_of(c.sc, c.x[:, :3])
    worst = int(np.argmin(clear))
    assert clear.min() >= 0.0, f"hull {-clear.min():.3f} m into land or an obstacle at t = {c.t[worst]:.1f} s"
    harbor = Polygon(c.sc.harbor.polygon)
    obstacles = [Polygon(o.polygon) for o in c.sc.obstacles]
    hull = load_vessel(c.sc.vessel.model).hull
    for eta in c.x[::10, :3]:  # an independent check with shapely, every second
        h = Polygon(hull_at_pose(hull, eta))
        assert harbor.buffer(1e-9).contains(h) and not any(h.intersects(o) for o in obstacles)


@pytest.mark.slow
def test_closed_loop_switches_waypoints_in_order_and_keeps_moving(closed_loop):
    c = closed_loop
    switches = [(t, e) for t, out in zip(c.times, c.outcomes) for e in out.events if e[0] == "waypoint_switch"]
    n_wp = len(c.method.route.waypoints)
    assert n_wp >= 3, "the obstacles should force at least two intermediate waypoints"
    assert [e[2]["index"] for _, e in switches] == list(range(1, n_wp))
    # a switch happens at the first planning instant with the hull inside the overlap (3.2.7) ...
    route = c.method.route
    for (t, e) in switches:
        j = e[2]["index"] - 1
        o = route.overlaps[route.path_overlaps[j]]
        x = c.x[int(round(t / c.sc.run.step_s)) - 1]
        assert np.all(points_in_halfspaces(o.A, o.b, hull_at_pose(route.hull, x[:3]), 0.05))
    # ... and the vessel does not stop at intermediate waypoints (thesis 4.1.1 / 4.2.1 stop-and-go)
    t_last = switches[-1][0]
    moving = (c.t > 20.0) & (c.t <= t_last)
    assert np.hypot(c.x[moving, 3], c.x[moving, 4]).min() > 0.15
    s = c.method.summary()
    assert s["switches"] == n_wp - 1 and s["active_waypoint"] == n_wp - 1 and not s["no_path"]
    assert s["waypoints"] == n_wp and s["regions"] >= n_wp and s["overlaps_kept"] >= n_wp - 1


@pytest.mark.slow
def test_closed_loop_plans_keep_the_hull_in_the_active_region(closed_loop):
    c = closed_loop
    route = c.method.route
    for out in c.outcomes:
        r, j = out.result, out.info["waypoint"]
        assert r.success, r.status
        assert np.allclose(out.goal, c.method._goals[j])
        A, b = route.waypoint_halfspaces[j]
        for eta in r.eta[1:]:
            assert np.all(points_in_halfspaces(A, b, hull_at_pose(route.hull, eta), 1e-3 + r.slack_max))
        assert r.slack_max < 1e-3


@pytest.mark.slow
def test_closed_loop_warm_starts_only_while_the_goal_stays(closed_loop):
    c = closed_loop
    warm = [out.info["warm_start"] for out in c.outcomes]
    switched = [any(e[0] == "waypoint_switch" for e in out.events) for out in c.outcomes]
    assert warm[0] is False
    for w, s in zip(warm[1:], switched[1:]):
        assert w is (not s)


# -- open loop: Northern Clipper, thesis 4.1.1 ---------------------------------------------------------------

def test_open_loop_segments_chain_from_the_end_of_the_previous_one():
    """Two T = 250 s segments: the plan is replayed into the plant, and the second segment starts where the
    first ended and aims at the next waypoint (switch at T, inside the overlap)."""
    sc = load_scenario(CLIPPER)
    p = load_vessel(sc.vessel.model)
    model = planning_model(sc.vessel.model)
    method = make_method(sc, model)
    assert isinstance(method, MethodA) and method.options.open_loop
    assert method.settings.margin_m == sc.planner.margin_m and sc.planner.period_s == sc.planner.horizon_s
    world = world_of(sc)
    plant = ClipperPlant(p)
    x = start_state(sc, model)
    x[6:8] = plant.initial_angles(0.0, 0.0)
    first = method.plan(0.0, x, world)
    assert first.result.success and first.info["waypoint"] == 0 and not first.info["goal_is_dock"]
    dt, T = sc.run.step_s, sc.planner.horizon_s
    etas = []
    for k in range(int(round(T / dt))):
        x = plant.advance(x, replay_command(first.result, k * dt, x[6:8]), dt)
        etas.append(x[:3].copy())
    assert clearance_of(sc, np.array(etas)).min() >= 0.0
    # the replay drifts from the plan (~7 m here, the azimuths run ahead of the plan), but the hull ended inside
    # the overlap, so the switch fires at T
    second = method.plan(T, x, world)
    assert second.result.success
    assert [e[2]["index"] for e in second.events if e[0] == "waypoint_switch"] == [1]
    assert second.info["waypoint"] == 1 and second.info["region"] == method.route.path[1]
    np.testing.assert_allclose(second.result.x[0], x)
    assert second.result.t[0] == T and not second.info["warm_start"]
    legs = method.summary()["legs"]
    assert [leg["waypoint"] for leg in legs] == [0, 1] and legs[0]["t_switch"] == T
    assert all(leg["solve_time_s"] > 0 for leg in legs)


@pytest.fixture(scope="module")
def milli_open_loop():
    """Method A on the milliAmpere obstacle map in open-loop mode (fast OCP) for the segment rules."""
    sc = load_scenario(MILLI)
    model = planning_model(sc.vessel.model)
    st = OCPSettings(horizon_s=120.0, intervals=60, max_halfspaces=4, margin_m=0.3)
    return sc, model, st


def test_open_loop_repeats_a_segment_that_ends_outside_the_overlap(milli_open_loop):
    sc, model, st = milli_open_loop
    method = MethodA(model, st, sc.harbor.polygon, MethodASettings(open_loop=True))
    world = world_of(sc)
    x = start_state(sc, model)
    a = method.plan(0.0, x, world)
    b = method.plan(120.0, x, world)  # the plant did not get into the overlap: same waypoint again
    assert a.info["waypoint"] == b.info["waypoint"] == 0
    assert not [e for e in b.events if e[0] == "waypoint_switch"]
    np.testing.assert_allclose(a.goal, b.goal)
    assert method.summary()["legs"][0]["solves"] == 2


def test_open_loop_keeps_planning_to_the_dock_after_the_last_segment(milli_open_loop):
    sc, model, st = milli_open_loop
    method = MethodA(model, st, sc.harbor.polygon, MethodASettings(open_loop=True))
    world = world_of(sc)
    method.plan(0.0, start_state(sc, model), world)
    last = len(method.route.waypoints) - 1
    x = np.zeros(model.nx)
    t = 0.0
    for j in range(last):  # each segment ends at its goal: the next one aims at the next waypoint
        x[:3] = method._goals[j]
        t += 120.0
        out = method.plan(t, x, world)
        assert out.info["waypoint"] == j + 1
    outs = [method.plan(t + 120.0 * k, x, world) for k in (1, 2)]  # not at the dock yet: more segments to it
    assert all(o.info["waypoint"] == last and o.info["goal_is_dock"] for o in outs)
    assert all(np.allclose(o.goal, sc.dock.pose) and o.result.success for o in outs)
    assert method.summary()["searches"] == 1


def test_open_loop_goals_are_the_centroids_and_closed_loop_goals_the_exits():
    sc = load_scenario(MILLI)
    model = planning_model(sc.vessel.model)
    st = OCPSettings(horizon_s=120.0, intervals=60, max_halfspaces=4)
    opened = MethodASettings(open_loop=True)
    assert opened.resolved_goal_point == "centroid" and MethodASettings().resolved_goal_point == "exit"
    m = MethodA(model, st, sc.harbor.polygon, opened)
    m._search(0.0, np.asarray(sc.start.pose), world_of(sc))
    route = m.route
    for j in range(len(route.path_overlaps)):
        np.testing.assert_allclose(m._goals[j][:2], route.waypoints[j][:2])  # the hull fits at the centroids


# -- goal poses ----------------------------------------------------------------------------------------------

@pytest.mark.parametrize("path", [MILLI, CLIPPER])
@pytest.mark.parametrize("goal_point", ["exit", "centroid"])
def test_goal_poses_hold_the_hull_inside_their_overlap_and_region(path, goal_point):
    sc = load_scenario(path)
    model = planning_model(sc.vessel.model)
    margin = 0.4
    m = MethodA(model, OCPSettings(max_halfspaces=4), sc.harbor.polygon, MethodASettings(goal_point=goal_point))
    m._search(0.0, np.asarray(sc.start.pose), world_of(sc))
    route = m.route
    goals = waypoint_goals(route, margin, goal_point)
    assert len(goals) == len(route.waypoints) and np.allclose(goals[-1], sc.dock.pose)
    for j, g in enumerate(goals[:-1]):
        o = route.overlaps[route.path_overlaps[j]]
        hull = hull_at_pose(route.hull, g)
        assert np.all(o.A @ hull.T <= o.b[:, None] - margin + 1e-6)
        A, b = route.waypoint_halfspaces[j]
        assert np.all(points_in_halfspaces(A, b, hull, 1e-6))
    if goal_point == "exit":  # each exit goal is at least as close to the next goal as the centroid is
        for j in range(len(goals) - 1):
            assert (np.hypot(*(goals[j][:2] - goals[j + 1][:2]))
                    <= np.hypot(*(route.waypoints[j][:2] - goals[j + 1][:2])) + 1e-6)


def test_goal_heading_turns_to_one_that_fits():
    """An overlap 4 m deep along the route and 9 m across holds the 5 m hull only turned across the route:
    the goal takes the nearest heading that fits (80 degrees from the route in 5 degree steps), so the
    switching rule can fire there."""
    from types import SimpleNamespace

    from planner.geometry.polygons import halfspaces

    verts = np.array([[20.0, 0.0], [24.0, 0.0], [24.0, 9.0], [20.0, 9.0]])
    A, b = halfspaces(verts)
    overlap = SimpleNamespace(vertices=verts, A=A, b=b)
    route = SimpleNamespace(hull=load_vessel("milliampere").hull, path_overlaps=(0,), overlaps=(overlap,),
                            waypoints=np.array([[22.0, 4.5, 0.0], [60.0, 4.5, 0.0]]))
    for goal_point in ("centroid", "exit"):
        g = waypoint_goals(route, 0.1, goal_point)[0]
        assert abs(abs(math.degrees(g[2])) - 80.0) < 1e-6
        assert np.all(A @ hull_at_pose(route.hull, g).T <= b[:, None] - 0.1 + 1e-9)
    assert waypoint_goals(route, 0.1, "centroid")[0][:2] == pytest.approx([22.0, 4.5])


def test_default_margins():
    milli, clipper = planning_model("milliampere"), planning_model("northern_clipper")
    assert default_margin(milli, False) == pytest.approx(0.28)
    assert default_margin(clipper, True) == pytest.approx(2.7)


# -- no path, map changes, failures ----------------------------------------------------------------------------

def test_no_path_gives_a_hold_plan_and_one_no_path_event():
    sc = load_scenario(NARROW)
    model = planning_model(sc.vessel.model)
    method = make_method(sc, model)
    world = world_of(sc)
    x = start_state(sc, model)
    first = method.plan(0.0, x, world)
    r = first.result
    assert r.status == "no_path" and r.solver == "hold"
    np.testing.assert_allclose(r.eta, np.tile(x[:3], (len(r.t), 1)))
    assert np.all(r.nu == 0) and np.all(r.commands[:, :3] == 0)
    kinds = [e[0] for e in first.events]
    assert kinds == ["no_path"] and "overlap" in first.events[0][1]
    again = method.plan(sc.planner.period_s, x, world)
    assert again.result.status == "no_path" and not again.events  # reported once per map
    s = method.summary()
    assert s["no_path"] and s["waypoints"] == 0 and s["overlaps_kept"] == 0 and "dropped" in s["no_path_reason"]


def test_a_map_change_searches_again_from_the_vessel_pose():
    sc = load_scenario(MILLI)
    model = planning_model(sc.vessel.model)
    method = MethodA(model, OCPSettings(horizon_s=120.0, intervals=60, max_halfspaces=4, margin_m=0.3),
                     sc.harbor.polygon)
    empty = world_of(sc, obstacles=())
    x = start_state(sc, model)
    a = method.plan(0.0, x, empty)
    assert a.result.success and len(method.route.waypoints) == 1 and a.info["goal_is_dock"]
    x[:3] = [75.0, 38.5, math.pi]
    b = method.plan(10.0, x, world_of(sc, version=1))
    replans = [e for e in b.events if e[0] == "replan"]
    assert len(replans) == 1 and "map changed" in replans[0][1] and replans[0][2]["route"] == 2
    route = method.route
    assert len(route.waypoints) > 1
    region = route.regions[route.path[0]]
    assert np.all(points_in_halfspaces(region.A, region.b, hull_at_pose(route.hull, x[:3]), 1e-6))
    assert b.result.success and not b.info["warm_start"]
    assert method.summary()["searches"] == 2


def test_moving_obstacles_are_left_out_of_the_decomposition():
    sc = load_scenario(MILLI)
    model = planning_model(sc.vessel.model)
    method = MethodA(model, OCPSettings(max_halfspaces=4), sc.harbor.polygon)
    boat = Obstacle(9, np.array([[60.0, 28.0], [62.0, 28.0], [62.0, 32.0], [60.0, 32.0]]), velocity=(0.0, 1.0))
    method._search(0.0, np.asarray(sc.start.pose), World(world_of(sc).harbor, np.asarray(sc.dock.pose), (boat,)))
    assert len(method.route.waypoints) == 1  # the harbor without the moving boat: straight to the dock


def test_a_failed_solve_is_returned_and_not_kept_as_the_warm_start():
    sc = load_scenario(MILLI)
    model = planning_model(sc.vessel.model)
    method = MethodA(model, OCPSettings(horizon_s=120.0, intervals=60, max_halfspaces=4, max_iter=1),
                     sc.harbor.polygon)
    out = method.plan(0.0, start_state(sc, model), world_of(sc))
    assert not out.result.success and out.result.status == "Maximum_Iterations_Exceeded"
    assert method.previous is None
    assert method.summary()["solve_failures"] == 1 and method.summary()["legs"][0]["failures"] == 1


def test_settings_are_checked():
    from planner.errors import PlannerConfigError

    with pytest.raises(PlannerConfigError, match="goal_point"):
        MethodASettings(goal_point="middle")
    with pytest.raises(PlannerConfigError, match="switch_tol_m"):
        MethodASettings(switch_tol_m=-1.0)


# -- recording -------------------------------------------------------------------------------------------------

class _Recorder:
    def __init__(self):
        self.logged: list[tuple[float, str, bool]] = []
        self.t = 0.0

    def set_time(self, t):
        self.t = t

    def log(self, path, *entity, static=False):
        self.logged.append((self.t, path, static))


def test_record_logs_the_route_when_it_changes_and_the_active_region_every_time():
    sc = load_scenario(MILLI)
    model = planning_model(sc.vessel.model)
    method = MethodA(model, OCPSettings(max_halfspaces=4), sc.harbor.polygon)
    world = world_of(sc)
    method._search(0.0, np.asarray(sc.start.pose), world)
    rec = _Recorder()
    method.record(rec, 0.0, world)
    method.record(rec, 10.0, world)
    paths = [p for _, p, _ in rec.logged]
    for name in ("regions", "overlaps", "edges", "route", "waypoints"):
        assert paths.count(f"world/method_a/{name}") == 1
    assert paths.count("world/method_a/active_region") == 2
    assert [t for t, p, _ in rec.logged if p.endswith("active_region")] == [0.0, 10.0]
