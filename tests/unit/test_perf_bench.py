"""The performance benchmark's own pieces (``benchmarks.perf``, ``benchmarks.thesis_ocp``); no time is asserted."""
from __future__ import annotations

import math

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon

from benchmarks.perf import Goal, Report, place_obstacles, verdict
from benchmarks.thesis_ocp import ThesisDockingOCP, ThesisSettings
from messages.scenario import load_scenario
from planner.ocp.models import MilliAmpereModel
from planner.ocp.problem import DockingOCP, OCPSettings

BOX = [[0.0, 0.0], [40.0, 0.0], [40.0, 30.0], [0.0, 30.0]]
# beam-on towards the quay (x = 0) at 0.6 m/s, 2.1 m from it with the hull: it cannot stop before the margin,
# so the wall rows, the margin and the slack all shape the optimum
X0 = np.array([3.5, 15.0, 1.57, 0.0, 0.6, 0.0])
GOAL = (2.0, 15.0, math.pi / 2)
T, N = 30.0, 10


@pytest.fixture(scope="module")
def model():
    return MilliAmpereModel()


@pytest.fixture(scope="module")
def berth(model):
    ocp = DockingOCP(model, OCPSettings(horizon_s=T, intervals=N, max_halfspaces=4, margin_m=0.3))
    res = ocp.solve(X0, GOAL, polygon=BOX)
    assert res.success, res.status
    return res


def _thesis(model, margin: float):
    ocp = ThesisDockingOCP(model, 4, ThesisSettings(horizon_s=T, intervals=N, margin_m=margin))
    res = ocp.solve(X0, GOAL, BOX)
    assert res.success, res.status
    return res


def test_thesis_like_formulation_lands_on_berths_optimum(model, berth):
    res = _thesis(model, 0.3)
    assert res.objective == pytest.approx(berth.objective, rel=1e-6)
    assert np.max(np.abs(res.x - berth.x)) < 1e-3
    assert np.max(np.abs(res.u - berth.u)) / model.f_max < 1e-3
    assert res.slack_max == pytest.approx(berth.slack_max, abs=1e-4)
    assert berth.slack_max > 1e-3  # the case leans on the wall, so the spatial rows are part of what is compared


def test_the_comparison_sees_a_different_problem(model, berth):
    """Without the margin the thesis-like problem is a different one, and the comparison above would fail."""
    res = _thesis(model, 0.0)
    assert abs(res.objective - berth.objective) > 1e-3 * abs(berth.objective)


def test_thesis_like_solve_reports_ipopt_and_collocation_data(model):
    ocp = ThesisDockingOCP(model, 4, ThesisSettings(horizon_s=T, intervals=N))
    res = ocp.solve(X0, GOAL, BOX, t0=5.0)
    assert res.t[0] == 5.0 and res.t[-1] == pytest.approx(5.0 + T)
    assert res.iterations > 0 and res.solve_time_s > 0
    assert res.xc.shape == (N, 3, 6)
    assert any(k.startswith("t_wall_nlp_") for k in ocp.stats)
    np.testing.assert_allclose(res.sample([5.0])[0], X0, atol=1e-9)
    with pytest.raises(ValueError, match="built for 4"):
        ocp.solve(X0, GOAL, [[0, 0], [40, 0], [45, 15], [40, 30], [0, 30]])


@pytest.mark.parametrize("goal, value, expected", [
    (Goal("median", 15.0, " ms"), 14.9, "met"),
    (Goal("median", 15.0, " ms"), 15.0, "met"),
    (Goal("median", 15.0, " ms"), 30.0, "missed by 2.0×"),
    (Goal("median", 15.0, " ms"), 114.0, "missed by 7.6×"),
    (Goal("ratio", 1.5, "×"), 5.4, "missed by 3.6×"),
    (Goal("rtf", 200.0, "×", at_least=True), 250.0, "met"),
    (Goal("rtf", 200.0, "×", at_least=True), 200.0, "met"),
    (Goal("rtf", 200.0, "×", at_least=True), 31.0, "missed by 6.5×"),
    (Goal("rtf", 200.0, "×", at_least=True), 0.0, "missed by inf×"),
    (Goal("median", 15.0, " ms"), None, "n/a"),
    (Goal("median", 15.0, " ms"), math.nan, "n/a"),
])
def test_goal_verdicts(goal, value, expected):
    assert goal.verdict(value) == expected
    row = verdict(goal, value)
    assert row["verdict"] == expected
    assert row["met"] is (None if expected == "n/a" else expected == "met")


def test_report_prints_each_goal_with_its_verdict():
    rep = Report("replans", "1. Replans", lines=["table"],
                 goals=[verdict(Goal("direct: warm replan median", 15.0, " ms"), 114.2),
                        verdict(Goal("docking demo: real-time factor", 200.0, "×", at_least=True), 250.0)])
    text = rep.text().splitlines()
    line = next(s for s in text if s.startswith("direct: warm replan median"))
    assert "≤ 15.0 ms" in line and "114 ms" in line and line.endswith("missed by 7.6×")
    line = next(s for s in text if s.startswith("docking demo"))
    assert "≥ 200×" in line and line.endswith("met")


def test_obstacles_are_placed_off_the_route_inside_the_harbor():
    sc = load_scenario("scenarios/milliampere_open_harbor.toml")
    obs = place_obstacles(sc, 10)
    assert obs == place_obstacles(sc, 10)  # seeded
    assert obs != place_obstacles(sc, 10, seed=16)
    harbor = Polygon(sc.harbor.polygon)
    route = LineString([sc.start.pose[:2], sc.dock.pose[:2]])
    polys = [Polygon(o.polygon) for o in obs]
    assert len(polys) == 10
    for i, p in enumerate(polys):
        assert harbor.buffer(-4.0).contains(p)
        assert route.distance(p) >= 12.0
        assert p.area == pytest.approx(2.5**2)
        assert all(p.distance(q) >= 6.0 for q in polys[i + 1:])
    assert not any(p.contains(Point(sc.dock.pose[:2])) for p in polys)


@pytest.mark.parametrize("name", ["socketpair", "zenoh"])
def test_the_transport_floors_cross_to_a_real_process_and_back(name):
    """The floors ``benchmarks.perf`` prints beside the lockstep goals: an echo in its own process, every payload
    back unchanged (the floor raises otherwise), one time per round trip after the warm-up."""
    from benchmarks import bench_lockstep

    res = bench_lockstep.floor(name, 30)
    assert res["mode"] == name and res["n"] == 30
    assert 0 < res["median_us"] <= res["p90_us"]
