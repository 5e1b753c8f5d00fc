"""Method B as a planning method (planner/method_b/method.py), offline: no processes, no Zenoh.

The closed-loop test runs the real pieces in plain Python: the milliAmpere simulation model (numpy RK4) as the
plant, the DP controller tracking each plan at 10 Hz, MethodB replanning every 10 s, with the planner process's
fallback (keep the last good plan while it covers the present, else hold). The hull checks use shapely on the
simulated trajectory, independently of the planner's geometry.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import shapely

from messages.scenario import load_scenario, scenario_from_dict
from planner.errors import PlannerConfigError
from planner.geometry.ellipses import Ellipse, _splits_for, chord_factor, fit_ellipse, hull_points, obstacle_ellipse
from planner.method_b.method import ENTITY_ROOT, MethodB, MethodBSettings
from planner.ocp.models import planning_model
from planner.ocp.problem import OCPSettings
from planner.world import Obstacle, World

ROOT = Path(__file__).resolve().parents[2]
SHARED = ROOT / "scenarios" / "milliampere_obstacles_closed_loop.toml"
LIMITATION = ROOT / "scenarios" / "limitation_local_optimum.toml"


def square(cx: float, cy: float, side: float = 10.0) -> list[list[float]]:
    h = side / 2
    return [[cx - h, cy - h], [cx + h, cy - h], [cx + h, cy + h], [cx - h, cy + h]]


# Fallback geometry for the closed-loop scenario (used until scenarios/milliampere_obstacles_closed_loop.toml
# exists): the milliAmpere open harbor with three 10 m squares across the direct path to the quay.
OWN = {
    "name": "warmstart_three_squares",
    "vessel": {"model": "milliampere"},
    "harbor": {"polygon": [[0, 0], [100, 0], [100, 60], [0, 60]], "quay": [3, 0]},
    "obstacles": [{"polygon": square(30, 38)}, {"polygon": square(45, 25)}, {"polygon": square(60, 36)}],
    "start": {"pose": [80.0, 45.0, 3.14159]},
    "dock": {"pose": [2.4, 30.0, 1.5708]},
    "planner": {"method": "B", "period_s": 10, "horizon_s": 120, "intervals": 60, "margin_m": 0.3},
    "run": {"max_time_s": 400},
}


def closed_loop_scenario():
    return load_scenario(SHARED) if SHARED.is_file() else scenario_from_dict(OWN, "tests/unit/test_warmstart.py")


def world_of(sc, version: int = 0, extra=()) -> World:
    obs = [np.asarray(o.polygon, dtype=float) for o in sc.obstacles if o.kind == "known"] + list(extra)
    return World(np.asarray(sc.harbor.polygon, dtype=float), np.asarray(sc.dock.pose, dtype=float),
                 tuple(Obstacle(i, o) for i, o in enumerate(obs)), version)


def x_at(pose, velocity=(0.0, 0.0, 0.0)) -> np.ndarray:
    return np.concatenate([np.asarray(pose, dtype=float), np.asarray(velocity, dtype=float)])


@pytest.fixture(scope="module")
def ma():
    return planning_model("milliampere")


@pytest.fixture(scope="module")
def own():
    return scenario_from_dict(OWN, "tests/unit/test_warmstart.py")


@pytest.fixture(scope="module")
def first(ma, own):
    """A MethodB that has made its first plan on the own scenario (shared by the read-only checks)."""
    mb = MethodB.from_scenario(own, ma)
    out = mb.plan(0.0, x_at(own.start.pose), world_of(own))
    return mb, out


# ------------------------------------------------------------------------------------------- ellipse margin
def test_chord_bound_keeps_segments_outside_the_ellipse():
    rng = np.random.default_rng(5)
    e = Ellipse(np.array([3.0, -2.0]), np.array([7.0, 2.5]), 0.4)
    c, s = math.cos(e.angle), math.sin(e.angle)
    worst = math.inf
    for _ in range(2000):
        length = rng.uniform(0.1, 12.0)
        k = chord_factor(length, e.semi_axes[1])
        # a segment whose ends lie on k E (the hardest case) in a random place and direction
        th = rng.uniform(0, 2 * math.pi)
        p0 = k * np.array([e.semi_axes[0] * math.cos(th), e.semi_axes[1] * math.sin(th)])
        d = rng.uniform(0, 2 * math.pi)
        for sign in (1.0, -1.0):
            p1 = p0 + sign * length * np.array([math.cos(d), math.sin(d)])
            q1 = (p1[0] / (k * e.semi_axes[0])) ** 2 + (p1[1] / (k * e.semi_axes[1])) ** 2
            if q1 < 1.0:
                continue
            pts = p0 + np.linspace(0, 1, 200)[:, None] * (p1 - p0)
            world = e.center + pts @ np.array([[c, s], [-s, c]])
            worst = min(worst, float(e.level(world).min()))
    assert worst >= 1.0 - 1e-9


def test_obstacle_ellipse_encloses_the_grown_obstacle():
    poly = shapely.Polygon(square(20, 10, 6))
    e = obstacle_ellipse(poly, clearance_m=0.8, chord_m=5.0, sweep_m=3.0)
    ring = np.asarray(poly.buffer(0.8, quad_segs=32).exterior.coords)
    assert e.level(ring).max() <= 1.0 + 1e-9
    base = fit_ellipse(poly, 0.8)
    k = chord_factor(5.0, base.semi_axes[1]) * chord_factor(3.0, base.semi_axes[1])
    assert e.semi_axes == pytest.approx(base.semi_axes * k)


def test_hull_points_split_edges_evenly_and_keep_the_vertices():
    hull = np.array([[2.5, -1.4], [2.5, 1.4], [-2.5, 1.4], [-2.5, -1.4]])
    pts = hull_points(hull, (0, 1, 0, 1))
    assert len(pts) == 6
    assert pts[0] == pytest.approx(hull[0]) and pts[1] == pytest.approx(hull[1])
    assert pts[2] == pytest.approx([0.0, 1.4]) and pts[5] == pytest.approx([0.0, -1.4])
    assert shapely.Polygon(hull).buffer(1e-9).covers(shapely.MultiPoint(pts))


def test_long_hulls_get_points_within_the_cap():
    clipper = planning_model("northern_clipper").hull
    splits = _splits_for(clipper, 10.0, 12)
    assert len(clipper) + sum(splits) <= 12
    # the two 66 m sides get the inserted points, the short bow and stern edges none
    lens = np.linalg.norm(np.roll(clipper, -1, axis=0) - clipper, axis=1)
    assert all(s > 0 for s, n in zip(splits, lens) if n > 60) and sum(splits) == 12 - len(clipper)
    assert _splits_for(clipper, 100.0, 12) == (0,) * len(clipper)


def test_settings_are_checked():
    for bad in ({"clearance_m": -1.0}, {"max_growth": 0.0}, {"max_hull_points": 2}, {"travel_fraction": 1.5}):
        with pytest.raises(PlannerConfigError, match="MethodBSettings"):
            MethodBSettings(**bad)


# ---------------------------------------------------------------------------------------------- first plan
def test_from_scenario_sizes_the_ocp(ma, own):
    mb = MethodB.from_scenario(own, ma)
    assert mb.name == "B"
    assert mb.settings.max_ellipses == 3 and mb.settings.horizon_s == 120 and mb.settings.intervals == 60
    assert mb.clearance == pytest.approx(0.3)  # the scenario's margin_m
    assert mb.settings.margin_m == pytest.approx(0.3)


def test_first_plan_uses_the_roadmap_guess_from_start_to_dock(first, own):
    mb, out = first
    assert out.result.success, out.result.status
    assert out.info["guess"] == "roadmap" and out.events == [] and mb.roadmap_on == "ellipses"
    t, eta, _ = mb.guess
    assert t[0] == pytest.approx(0.0) and t[-1] == pytest.approx(120.0)
    assert eta[0] == pytest.approx(own.start.pose)
    assert eta[-1, :2] == pytest.approx(own.dock.pose[:2])
    assert math.cos(eta[-1, 2] - own.dock.pose[2]) == pytest.approx(1.0)
    assert mb.roadmap.path[0] == pytest.approx(own.start.pose[:2])
    assert np.all(out.goal == np.asarray(own.dock.pose))


def test_plan_keeps_hull_points_outside_ellipses_and_hull_off_obstacles(first, own, ma):
    mb, out = first
    res = out.result
    pts = np.einsum("kij,pj->kpi", np.stack([np.array([[math.cos(p), -math.sin(p)], [math.sin(p), math.cos(p)]])
                                              for p in res.eta[1:, 2]]), mb.points) + res.eta[1:, None, :2]
    for e in mb.ellipses:
        assert e.level(pts.reshape(-1, 2)).min() >= 1.0 - 1e-6
    # between the constrained points and instants too: the planned hull, sampled 20 times per interval
    ts = np.linspace(res.t[0], res.t[-1], 20 * (len(res.t) - 1) + 1)
    eta = res.sample(ts)[:, :3]
    hulls = [shapely.Polygon(np.column_stack([x + math.cos(p) * ma.hull[:, 0] - math.sin(p) * ma.hull[:, 1],
                                              y + math.sin(p) * ma.hull[:, 0] + math.cos(p) * ma.hull[:, 1]]))
             for x, y, p in eta]
    for o in own.obstacles:
        d = shapely.distance(shapely.Polygon(o.polygon), hulls)
        assert d.min() > 0.0


def test_summary_reports_the_roadmap(first):
    mb, _ = first
    s = mb.summary()
    for key in ("roadmap_nodes", "waypoints", "inflation_m", "no_path"):
        assert key in s
    assert s["roadmap_nodes"] == len(mb.roadmap.nodes) > 0
    assert s["waypoints"] == len(mb.roadmap.waypoints) >= 2
    assert s["no_path"] is False and s["solves"] == 1 and s["roadmap_builds"] == 1


class FakeRecorder:
    def __init__(self):
        self.logged: list[tuple[str, bool]] = []

    def log(self, path, *entity, static=False):
        self.logged.append((path, static))

    def set_time(self, t):
        pass


def test_record_logs_the_geometry_on_the_timeline_once_per_change(ma, own):
    mb = MethodB.from_scenario(own, ma)
    rec = FakeRecorder()
    mb.record(rec, 0.0, world_of(own))
    assert rec.logged == []  # nothing planned yet
    mb.plan(0.0, x_at(own.start.pose), world_of(own))
    mb.record(rec, 0.0, world_of(own))
    paths = {p for p, _ in rec.logged}
    assert paths == {f"{ENTITY_ROOT}/{n}" for n in ("triangles", "medial_axis", "route", "waypoints",
                                                    "initial_guess", "ellipses")}
    assert not any(static for _, static in rec.logged)  # timed: a re-built road map shows when it was built
    rec.logged.clear()
    mb.plan(10.0, mb.previous.sample([10.0])[0], world_of(own))
    mb.record(rec, 10.0, world_of(own))
    assert rec.logged == []  # a warm-started replan changes no map data


# --------------------------------------------------------------------------------------------- replanning
def test_replan_warm_starts_from_the_shifted_plan(ma, own):
    mb = MethodB.from_scenario(own, ma)
    w = world_of(own)
    mb.plan(0.0, x_at(own.start.pose), w)
    x10 = mb.previous.sample([10.0])[0]
    out = mb.plan(10.0, x10, w)
    assert out.result.success and out.info["guess"] == "shifted" and out.events == []
    assert mb.summary()["roadmap_builds"] == 1 and mb.summary()["guess_builds"] == 1


def test_map_change_rebuilds_the_roadmap_from_the_current_pose(ma, own):
    mb = MethodB.from_scenario(own, ma)
    mb.plan(0.0, x_at(own.start.pose), world_of(own))
    x_now = mb.previous.sample([40.0])[0]
    # a new obstacle right ahead on the planned route
    ahead = mb.previous.sample([75.0])[0]
    new = np.array(square(float(ahead[0]), float(ahead[1]), 8.0))
    w1 = world_of(own, version=1, extra=[new])
    out = mb.plan(40.0, x_now, w1)
    kinds = [k for k, _, _ in out.events]
    assert kinds == ["replan"]
    assert "map changed" in out.events[0][1] and out.events[0][2]["map_version"] == 1
    assert out.info["guess"] == "roadmap"
    assert mb.roadmap.path[0] == pytest.approx(x_now[:2])
    assert mb.guess[0][0] == pytest.approx(40.0)
    assert mb.guess[1][0] == pytest.approx(x_now[:3])
    assert mb.guess[1][-1, :2] == pytest.approx(own.dock.pose[:2])
    assert mb.summary()["roadmap_builds"] == 2 and len(mb.ellipses) == 4
    # the new route keeps the hull clear of the new obstacle along the reduced waypoints
    line = shapely.LineString(mb.roadmap.waypoints)
    assert shapely.distance(line, shapely.Polygon(new)) >= mb.half_width
    assert out.result.success, out.result.status


def test_no_path_holds_and_never_raises(ma, own):
    mb = MethodB.from_scenario(own, ma)
    wall = np.array([[70.0, 0.0], [72.0, 0.0], [72.0, 60.0], [70.0, 60.0]])
    w = World(np.asarray(own.harbor.polygon, float), np.asarray(own.dock.pose), (Obstacle(0, wall),), 3)
    x0 = x_at(own.start.pose, (0.4, 0.0, 0.0))
    out = mb.plan(0.0, x0, w)
    assert out.result.status == "no_path"
    assert [k for k, _, _ in out.events] == ["no_path"]
    assert np.allclose(out.result.eta, x0[:3]) and np.allclose(out.result.nu, 0.0)
    assert out.result.t[0] == 0.0 and out.info["no_path"] is True
    again = mb.plan(10.0, x0, w)
    assert again.result.status == "no_path" and again.events == []  # reported once per map version
    assert mb.summary()["no_path"] is True and mb.previous is None


def test_slack_weight_is_raised_only_for_the_quadratic_objective(ma, own):
    mb = MethodB.from_scenario(own, ma)
    assert mb._slack_weights(mb.ocp, x_at(own.start.pose), np.asarray(own.dock.pose)) is None
    clip = planning_model("northern_clipper")
    sc = load_scenario(ROOT / "scenarios" / "clipper_open_harbor.toml")
    cb = MethodB.from_scenario(sc, clip)
    x0 = np.concatenate([sc.start.pose, np.zeros(5)])
    w = cb._slack_weights(cb.ocp, x0, np.asarray(sc.dock.pose))
    d = math.hypot(sc.start.pose[0] - sc.dock.pose[0], sc.start.pose[1] - sc.dock.pose[1])
    assert w.slack == pytest.approx(10 * 2 * max(w.Q_eta[:2]) * d) and w.Q_eta == cb.ocp.objective.weights.Q_eta


def test_failed_solve_is_returned_and_not_kept(ma, own):
    sc = own
    mb = MethodB(ma, OCPSettings(horizon_s=120, intervals=60, max_halfspaces=4, max_ellipses=3, max_iter=2),
                 np.asarray(sc.harbor.polygon, float), dock=sc.dock.pose, start=sc.start.pose,
                 expected_obstacles=[np.asarray(o.polygon, float) for o in sc.obstacles])
    out = mb.plan(0.0, x_at(sc.start.pose), world_of(sc))
    assert not out.result.success and mb.previous is None
    # a failed road-map guess is retried at once from rest where the vessel is; both fail here (2 iterations)
    assert out.info["guess"] == "hold" and "guess_failed" in out.info
    nxt = mb.plan(10.0, x_at(sc.start.pose), world_of(sc))
    # the next instant rebuilds the road map from the current pose and tries its guess again first
    assert nxt.info["guess_failed"].startswith("roadmap") and mb.previous is None
    assert mb.summary()["solve_failures"] == 2 and mb.summary()["roadmap_builds"] == 2


# -------------------------------------------------------------------------------------------- closed loop
def simulate(sc, model, t_max: float, world_at=None, stop_when_docked: bool = True):
    """Plant + DP controller + MethodB; returns (method, states (n, 6) every 0.1 s, dock time or None, outcomes)."""
    from controller.dp import DPController
    from controller.reference import TrajectoryReference
    from fmus.milliampere import MilliAmpereModel as Plant
    from fmus.params import load_vessel

    params = load_vessel(sc.vessel.model)
    plant, ctl = Plant(params), DPController(params, dt=0.1)
    names = list(params.commands)
    mb = MethodB.from_scenario(sc, model)
    dock = np.asarray(sc.dock.pose, dtype=float)
    every = int(round(sc.planner.period_s / 0.1))
    x = x_at(sc.start.pose, sc.start.velocity)
    states, good, ref, at_rest_since, docked_at, outcomes = [x.copy()], None, None, None, None, []
    half = float(np.max(np.abs(params.hull[:, 0])))
    for k in range(int(round(t_max / 0.1))):
        t = k * 0.1
        if k % every == 0:
            out = mb.plan(t, x, world_at(t) if world_at else world_of(sc))
            outcomes.append(out)
            if out.result.success:
                good = out.result
            elif good is None or good.t[-1] <= t + 1e-9:
                good = out.result if out.result.status in ("hold", "no_path") else mb.hold(t, x, "hold")
            ref = TrajectoryReference.from_arrays(good.t, good.eta, good.nu, tau_ff=good.tau)
        o = ctl.step(x[:3], x[3:], ref.at(t))
        x = plant.advance(x, [o.commands[n] for n in names], 0.1)
        states.append(x.copy())
        err = math.hypot(x[0] - dock[0], x[1] - dock[1])
        dpsi = abs(math.remainder(x[2] - dock[2], 2 * math.pi))
        rest = math.hypot(x[3], x[4]) < sc.dock.speed_tolerance and abs(x[5]) * half < sc.dock.speed_tolerance
        if err < sc.dock.position_tolerance_m and dpsi < math.radians(sc.dock.heading_tolerance_deg) and rest:
            at_rest_since = t if at_rest_since is None else at_rest_since
            if t - at_rest_since >= sc.dock.hold_s and docked_at is None:
                docked_at = at_rest_since
                if stop_when_docked:
                    break
        else:
            at_rest_since = None
    return mb, np.array(states), docked_at, outcomes


def hull_world(hull: np.ndarray, states: np.ndarray) -> np.ndarray:
    c, s = np.cos(states[:, 2])[:, None], np.sin(states[:, 2])[:, None]
    return np.stack([c * hull[None, :, 0] - s * hull[None, :, 1] + states[:, 0:1],
                     s * hull[None, :, 0] + c * hull[None, :, 1] + states[:, 1:2]], axis=-1)


@pytest.mark.slow
def test_closed_loop_docks_around_three_obstacles(ma):
    sc = closed_loop_scenario()
    mb, states, docked_at, outcomes = simulate(sc, ma, min(sc.run.max_time_s, 400.0))
    assert docked_at is not None, f"not docked; final state {states[-1].round(2).tolist()}"
    verts = hull_world(ma.hull, states)  # (n, 4, 2)
    harbor = shapely.Polygon(sc.harbor.polygon)
    pts = shapely.points(verts.reshape(-1, 2))
    assert shapely.covers(harbor, pts).all(), "a simulated hull vertex left the harbor"
    hulls = shapely.polygons(verts)
    for o in sc.obstacles:
        poly = shapely.Polygon(o.polygon)
        assert not shapely.intersects(poly, pts).any(), "a simulated hull vertex entered an obstacle"
        assert not shapely.intersects(poly, hulls).any(), "the simulated hull touched an obstacle"
    s = mb.summary()
    assert s["roadmap_builds"] == 1 and s["solve_failures"] == 0 and s["roadmap_on"] == "ellipses"
    assert all(o.result.slack_max < 1e-3 for o in outcomes)  # no plan cuts into the harbor edge
    assert docked_at < 300.0


@pytest.mark.slow
def test_limitation_local_optimum_stalls_next_to_the_barrier(ma):
    sc = load_scenario(LIMITATION)
    mb, states, docked_at, outcomes = simulate(sc, ma, 200.0, stop_when_docked=False)
    assert docked_at is None
    # the ellipse road map has no hull-wide route; the polygon one runs through the gap the ellipses close
    assert mb.roadmap_on == "obstacles" and len(mb.roadmap.waypoints) == 2
    first = outcomes[0]
    assert "Infeasible" in first.info["guess_failed"] and first.info["guess"] == "hold" and first.result.success
    last = states[-200:]
    assert np.ptp(last[:, 0]) < 0.5 and np.ptp(last[:, 1]) < 0.5  # at rest for the last 20 s
    barrier = shapely.union_all([shapely.Polygon(o.polygon) for o in sc.obstacles])
    hull = shapely.Polygon(hull_world(ma.hull, states[-1:])[0])
    assert 0.0 < shapely.distance(barrier, hull) < 3.0  # pressed against the ellipses, next to the barrier
    assert math.hypot(*(states[-1, :2] - np.asarray(sc.dock.pose[:2]))) > 20.0
