"""The docking OCP builder (planner.ocp.problem): objective pieces, geometry, solves, parameters, failures, warm starts.

Timing is never asserted here; ``python -m benchmarks.bench_ocp`` measures it.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
import shapely

from planner.errors import PlannerConfigError, PlannerError
from planner.ocp.models import MilliAmpereModel, NorthernClipperModel
from planner.ocp.problem import (
    DockingOCP,
    Ellipse,
    InitialGuess,
    OCPResult,
    OCPSettings,
    PseudoHuberWeights,
    QuadraticWeights,
    guess_from_trajectory,
    heading_penalty,
    hold_plan,
    initial_guess_from_path,
    polygon_halfspaces,
    pseudo_huber,
    rank_penalty,
    shift,
    wrap_to_pi,
)

BOX = [[0.0, 0.0], [120.0, 0.0], [120.0, 80.0], [0.0, 80.0]]
X0 = np.array([60.0, 40.0, math.pi / 2, 0.0, 0.0, 0.0])
DOCK = (10.0, 40.0, math.pi)


@pytest.fixture(scope="module")
def ma():
    return MilliAmpereModel()


@pytest.fixture(scope="module")
def ocp(ma):
    """The production configuration: T = 120 s, N = 60, d = 3, 16 polygon rows, IPOPT."""
    return DockingOCP(ma, OCPSettings())


@pytest.fixture(scope="module")
def base(ocp):
    return ocp.solve(X0, DOCK, polygon=BOX)


def world_vertices(model, x):
    """Hull vertices in NED for states x (n, >=3): shape (n, n_vertices, 2)."""
    c, s = np.cos(x[:, 2])[:, None], np.sin(x[:, 2])[:, None]
    vx, vy = model.hull[:, 0][None, :], model.hull[:, 1][None, :]
    return np.stack([x[:, 0:1] + c * vx - s * vy, x[:, 1:2] + s * vx + c * vy], axis=-1)


def excursion(model, x, polygon):
    """max over states, vertices and edges of A v - b (m): <= 0 inside."""
    A, b = polygon_halfspaces(polygon)
    v = world_vertices(model, x).reshape(-1, 2)
    return float(np.max(v @ A.T - b))


def fine(result, per_interval=40):
    n = len(result.t) - 1
    return result.sample(np.linspace(result.t[0], result.t[-1], n * per_interval + 1))


# ---------------------------------------------------------------------------------------------- objective pieces
def test_pseudo_huber_values():
    assert float(pseudo_huber(0.0, 0.0, 10.0)) == 0.0
    assert float(pseudo_huber(6.0, 8.0, 10.0)) == pytest.approx(100.0 * (math.sqrt(2.0) - 1.0))
    assert float(pseudo_huber(0.3, 0.4, 10.0)) == pytest.approx(0.25 / 2, rel=1e-3)  # quadratic near the goal
    assert float(pseudo_huber(1000.0, 0.0, 10.0)) == pytest.approx(100.0 * (math.sqrt(1.0 + 1e4) - 1.0))
    assert float(pseudo_huber(1000.0, 0.0, 10.0)) == pytest.approx(10.0 * 1000.0 - 100.0, rel=1e-3)  # linear far


def test_heading_penalty_values_and_wrap():
    assert float(heading_penalty(math.pi, 0.0, 0.0, 10.0)) == pytest.approx(1.0)
    assert float(heading_penalty(0.0, 3.0, 4.0, 10.0)) == 0.0
    assert float(heading_penalty(2 * math.pi, 0.0, 0.0, 10.0)) == pytest.approx(0.0, abs=1e-15)
    assert float(heading_penalty(0.5 + 2 * math.pi, 1.0, 2.0, 10.0)) == pytest.approx(
        float(heading_penalty(0.5, 1.0, 2.0, 10.0)))
    want = (1 - math.cos(math.pi / 2)) / 2 * math.exp(-100.0 / 200.0)
    assert float(heading_penalty(math.pi / 2, 6.0, 8.0, 10.0)) == pytest.approx(want)


def test_rank_penalty_det_formula():
    nc = NorthernClipperModel()
    T = np.array(nc.thrust_matrix(np.zeros(8)))
    np.testing.assert_allclose(T, [[1, 1, 0], [0, 0, 1], [-7, 7, 35]])
    assert float(rank_penalty(T, (1.0, 1.0, 1.0), 1.0, 1e-3)) == pytest.approx(1.0 / (1e-3 + 196.0))
    a = (0.3, -1.1)
    T = nc.params.T(*a)
    W = np.array([2.0, 0.5, 3.0])
    want = 2.0 / (1e-3 + np.linalg.det(T @ np.diag(1 / W) @ T.T))
    assert float(rank_penalty(T, W, 2.0, 1e-3)) == pytest.approx(want, rel=1e-12)
    # Both azimuths sideways: T has rank 2 and the penalty is rho / eps.
    T = nc.params.T(math.pi / 2, math.pi / 2)
    assert float(rank_penalty(T, (1, 1, 1), 1.0, 1e-3)) == pytest.approx(1e3, rel=1e-6)


def test_weights_validation():
    assert PseudoHuberWeights().vector().tolist() == [10, 20, 0, 200, 100, 1e-2, 1e-2, 1e-2, 1e-2, 1e3]
    assert QuadraticWeights().vector()[:10].tolist() == [10, 10, 1000, 0, 0, 0, 1e-7, 1e-7, 1e-7, 1e3]
    with pytest.raises(PlannerConfigError, match="Q"):
        PseudoHuberWeights(Q=(1.0, 2.0))
    with pytest.raises(PlannerConfigError, match="delta"):
        PseudoHuberWeights(delta=0.0)
    with pytest.raises(PlannerConfigError, match="W"):
        QuadraticWeights(W=(1.0, 0.0, 1.0))


def test_wrap_to_pi():
    np.testing.assert_allclose(wrap_to_pi([0.0, 3 * math.pi / 2, -3 * math.pi / 2, 7.0]),
                               [0.0, -math.pi / 2, math.pi / 2, 7.0 - 2 * math.pi])


# ---------------------------------------------------------------------------------------------- geometry
def test_polygon_halfspaces_forms_agree():
    A, b = polygon_halfspaces(BOX)
    inside, outside = np.array([60.0, 40.0]), np.array([130.0, 40.0])
    assert np.all(A @ inside <= b) and not np.all(A @ outside <= b)
    np.testing.assert_allclose(np.linalg.norm(A, axis=1), 1.0)
    for other in (BOX[::-1], shapely.Polygon(BOX), [[0, 0], [60, 0], [120, 0], [120, 80], [0, 80]]):
        A2, b2 = polygon_halfspaces(other)
        assert len(b2) == 4  # orientation does not matter; a collinear vertex adds no row
        rows = {tuple(np.round(np.append(a, bb), 9)) for a, bb in zip(A2, b2)}
        assert rows == {tuple(np.round(np.append(a, bb), 9)) for a, bb in zip(A, b)}
    A3, b3 = polygon_halfspaces((np.array([[2.0, 0.0], [0.0, -3.0]]), np.array([4.0, 3.0])))
    np.testing.assert_allclose(A3, [[1, 0], [0, -1]])
    np.testing.assert_allclose(b3, [2, 1])


def test_polygon_errors_say_how_to_fix():
    with pytest.raises(PlannerConfigError, match="not convex.*method A"):
        polygon_halfspaces([[0, 0], [10, 0], [5, 2], [10, 10], [0, 10]])
    with pytest.raises(PlannerConfigError, match="holes"):
        polygon_halfspaces(shapely.Polygon(BOX, [[[10, 10], [20, 10], [20, 20]]]))
    with pytest.raises(PlannerConfigError, match="zero rows"):
        polygon_halfspaces((np.zeros((1, 2)), np.ones(1)))


# ---------------------------------------------------------------------------------------------- config errors
def test_config_errors(ocp):
    with pytest.raises(PlannerConfigError, match="max_halfspaces=20"):
        circle = [[60 + 30 * math.cos(a), 40 + 30 * math.sin(a)] for a in np.linspace(0, 2 * math.pi, 21)[:-1]]
        ocp.solve(X0, DOCK, polygon=circle)
    with pytest.raises(PlannerConfigError, match="full milliampere state"):
        ocp.solve(X0[:3], DOCK, polygon=BOX)
    with pytest.raises(PlannerConfigError, match="goal"):
        ocp.solve(X0, (1.0, 2.0), polygon=BOX)
    with pytest.raises(PlannerConfigError, match="max_ellipses"):
        ocp.solve(X0, DOCK, polygon=BOX, ellipses=[Ellipse(30, 40, 3, 3)])
    with pytest.raises(PlannerConfigError, match="same grid"):
        ocp.solve(X0, DOCK, polygon=BOX, warm_start=InitialGuess(t=np.zeros(3), x=np.zeros((3, 6)),
                                                                   u=np.zeros((2, 4))))
    with pytest.raises(PlannerConfigError, match="PseudoHuberWeights"):
        ocp.solve(X0, DOCK, polygon=BOX, weights=QuadraticWeights())
    with pytest.raises(PlannerConfigError, match="solver"):
        OCPSettings(solver="snopt")
    with pytest.raises(PlannerConfigError, match="intervals"):
        OCPSettings(intervals=0)
    assert issubclass(PlannerConfigError, PlannerError) and issubclass(PlannerError, RuntimeError)


# ---------------------------------------------------------------------------------------------- milliAmpere solves
def test_milliampere_converges_inside_and_closer(ma, ocp, base):
    r = base
    assert isinstance(r, OCPResult)
    assert r.success, r.status
    assert r.status == "Solve_Succeeded" and r.solver == "ipopt" and r.linear_solver == "mumps"
    assert r.x.shape == (61, 6) and r.u.shape == (60, 4) and r.tau.shape == (60, 3)
    assert r.commands.shape == (60, 4) and r.command_names == ("fx1", "fy1", "fx2", "fy2")
    np.testing.assert_allclose(r.t, np.linspace(0, 120, 61))
    np.testing.assert_array_equal(r.x[0], X0)
    assert r.slack_max < 1e-6
    assert excursion(ma, r.x, BOX) <= 1e-6
    assert excursion(ma, fine(r), BOX) <= 1e-6
    d0 = math.dist(X0[:2], DOCK[:2])
    dist = np.hypot(r.x[:, 0] - DOCK[0], r.x[:, 1] - DOCK[1])
    assert dist[-1] < 0.25 * d0 and dist.min() < 0.15 * d0
    assert abs(wrap_to_pi(r.x[-1, 2] - DOCK[2])) < math.radians(30)
    assert np.all(np.hypot(r.u[:, 0], r.u[:, 1]) <= ma.f_max * (1 + 1e-6))
    assert np.all(np.hypot(r.u[:, 2], r.u[:, 3]) <= ma.f_max * (1 + 1e-6))
    assert r.iterations > 0 and r.solve_time_s > 0


def test_milliampere_plan_is_dynamically_consistent(ma, base):
    """RK4 on the CasADi ODE with the planned piecewise-constant controls reproduces the planned states."""
    r, h_int = base, 0.1
    x = r.x[0].copy()
    worst = 0.0
    for k in range(len(r.u)):
        for _ in range(int(round((r.t[k + 1] - r.t[k]) / h_int))):
            k1 = ma.xdot(x, r.u[k])
            k2 = ma.xdot(x + h_int / 2 * k1, r.u[k])
            k3 = ma.xdot(x + h_int / 2 * k2, r.u[k])
            k4 = ma.xdot(x + h_int * k3, r.u[k])
            x = x + h_int / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        worst = max(worst, float(np.hypot(*(x[:2] - r.x[k + 1, :2]))))
    assert worst < 0.1  # metres, open loop over 120 s


def test_milliampere_active_wall_stays_inside(ma, ocp):
    """A goal behind the quay wall presses the bow against x = 0: constraints active, slack ~0, the hull inside
    at the boundaries and on the resampled polynomials."""
    r = ocp.solve(X0, (3.0, 40.0, math.pi), polygon=BOX)
    assert r.success, r.status
    assert r.slack_max < 1e-6
    assert excursion(ma, r.x, BOX) == pytest.approx(0.0, abs=1e-6)  # touching
    assert excursion(ma, fine(r), BOX) <= 1e-6


def test_sample_matches_boundaries(base):
    np.testing.assert_allclose(base.sample(base.t), base.x, atol=1e-7)
    mid = base.sample(base.t[:-1] + 1.0)
    assert np.all(np.isfinite(mid)) and mid.shape == (60, 6)


@pytest.mark.slow
def test_parameters_really_are_parameters(ma, ocp):
    """Re-solving the built problem with a new x0, goal and polygon equals solving a freshly built one."""
    ocp.solve(X0, DOCK, polygon=BOX)
    x0 = np.array([30.0, 20.0, 0.3, 0.5, 0.0, 0.0])
    goal = (70.0, 30.0, -2.5)
    poly = [[5.0, 5.0], [90.0, 0.0], [100.0, 50.0], [20.0, 60.0], [0.0, 30.0]]
    again = ocp.solve(x0, goal, polygon=poly)
    fresh = DockingOCP(ma, OCPSettings()).solve(x0, goal, polygon=poly)
    assert again.success and fresh.success
    np.testing.assert_allclose(again.x, fresh.x, atol=1e-8)
    np.testing.assert_allclose(again.u, fresh.u, atol=1e-6)
    assert again.objective == pytest.approx(fresh.objective, rel=1e-10)
    assert excursion(ma, again.x, poly) <= 1e-6


def test_weights_are_parameters(ocp, base):
    heavy = ocp.solve(X0, DOCK, polygon=BOX, weights=PseudoHuberWeights(R=(1.0, 1.0, 1.0, 1.0)))
    assert heavy.success
    assert np.abs(heavy.u).max() < np.abs(base.u).max()


def test_warm_start_from_shift_converges(ocp, base):
    x10 = base.sample(10.0)[0]
    cold = ocp.solve(x10, DOCK, polygon=BOX, t0=10.0)
    guess = shift(base, 10.0)
    assert guess.x.shape == base.x.shape and guess.xc.shape == base.xc.shape
    np.testing.assert_allclose(guess.x[0], x10, atol=1e-9)
    np.testing.assert_allclose(guess.x[-1, 3:6], 0.0)  # tail held at rest
    warm = ocp.solve(x10, DOCK, polygon=BOX, warm_start=guess, t0=10.0)
    assert cold.success and warm.success
    print(f"replan at 10 s: cold {cold.iterations} iterations, shift() warm start {warm.iterations}")
    assert warm.iterations < ocp.settings.max_iter
    np.testing.assert_allclose(warm.t, 10.0 + np.linspace(0, 120, 61))
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-3)  # same optimum
    exact = ocp.solve(X0, DOCK, polygon=BOX, warm_start=base)
    assert exact.success and exact.iterations <= base.iterations  # primal only: IPOPT restarts its barrier


def test_initial_guess_from_path(ma, ocp):
    wp = [(60.0, 40.0), (40.0, 60.0), (10.0, 40.0)]
    g = initial_guess_from_path(ma, wp, 120.0, 60, x0=X0)
    assert g.x.shape == (61, 6) and g.u.shape == (60, 4)
    np.testing.assert_array_equal(g.x[0], X0)
    np.testing.assert_allclose(g.x[-1, :2], wp[-1])
    length = math.dist(wp[0], wp[1]) + math.dist(wp[1], wp[2])
    np.testing.assert_allclose(g.x[1:-1, 3], length / 120.0)
    assert g.x[5, 2] == pytest.approx(math.atan2(20, -20))
    steps = np.hypot(*np.diff(g.x[:, :2], axis=0).T)
    np.testing.assert_allclose(steps[1:], length / 60, rtol=0.35)  # constant speed (corner steps are chords)
    r = ocp.solve(X0, DOCK, polygon=BOX, warm_start=g)
    assert r.success, r.status
    early = initial_guess_from_path(ma, wp, 120.0, 60, x0=X0, speed=1.0)
    np.testing.assert_allclose(early.x[-10:, :2], np.tile(wp[-1], (10, 1)))
    np.testing.assert_allclose(early.x[-10:, 3:6], 0.0)


def test_guess_from_trajectory(ma):
    t = np.linspace(0, 120, 61)
    eta = np.column_stack([np.linspace(60, 10, 61), np.full(61, 40.0), np.full(61, math.pi)])
    nu = np.tile([50 / 120, 0.0, 0.0], (61, 1))
    g = guess_from_trajectory(ma, t, eta, nu, x0=X0)
    np.testing.assert_array_equal(g.x[0], X0)
    np.testing.assert_allclose(g.x[1:, 0:3], eta[1:])
    with pytest.raises(PlannerConfigError):
        guess_from_trajectory(ma, t, eta[:-1], nu)


@pytest.mark.slow
def test_ellipse_obstacle_avoided(ma):
    ocp = DockingOCP(ma, OCPSettings(max_halfspaces=4, max_ellipses=2))
    obstacle = Ellipse(35.0, 40.0, 12.0, 4.0, 0.6)
    guess = initial_guess_from_path(ma, [(60, 40), (35, 55), (10, 40)], 120.0, 60, x0=X0)
    r = ocp.solve(X0, DOCK, polygon=BOX, ellipses=[obstacle], warm_start=guess)
    assert r.success, r.status
    v = world_vertices(ma, r.x[1:]).reshape(-1, 2) - [obstacle.x, obstacle.y]
    c, s = math.cos(obstacle.angle), math.sin(obstacle.angle)
    level = ((c * v[:, 0] + s * v[:, 1]) / obstacle.a) ** 2 + ((-s * v[:, 0] + c * v[:, 1]) / obstacle.b) ** 2
    assert level.min() >= 1 - 1e-6
    assert excursion(ma, r.x, BOX) <= 1e-6


# ---------------------------------------------------------------------------------------------- failures
@pytest.fixture(scope="module")
def hard_ocp(ma):
    return DockingOCP(ma, OCPSettings(max_halfspaces=4, slack=False, max_iter=150))


def test_infeasible_start_outside_polygon_returns_failure(hard_ocp):
    x0 = np.array([150.0, 40.0, 0.0, 0.0, 0.0, 0.0])
    r = hard_ocp.solve(x0, DOCK, polygon=BOX)
    assert not r.success
    assert r.status != "Solve_Succeeded" and r.status
    assert r.x.shape == (61, 6) and np.all(np.isfinite(r.x))
    np.testing.assert_array_equal(r.x[0], x0)


def test_hull_cannot_fit_returns_failure(hard_ocp):
    tiny = [[59.0, 39.0], [61.0, 39.0], [61.0, 41.0], [59.0, 41.0]]  # 2 x 2 m, hull 5 x 2.8 m
    r = hard_ocp.solve(X0, (60.0, 40.0, 0.0), polygon=tiny)
    assert not r.success and r.status != "Solve_Succeeded"


def test_contradictory_speed_bound_returns_failure():
    """x0 moves at 3 m/s but the model bounds |u| <= 1 m/s: no deceleration makes the collocation states
    feasible, and the solve reports it instead of raising."""
    model = MilliAmpereModel(nu_max=(1.0, 1.0, 0.5))
    r = DockingOCP(model, OCPSettings(max_halfspaces=4, max_iter=100)).solve(
        np.array([60.0, 40.0, 0.0, 3.0, 0.0, 0.0]), DOCK, polygon=BOX)
    assert not r.success and r.status != "Solve_Succeeded"


# ---------------------------------------------------------------------------------------------- hold plan
def test_hold_plan(ma, ocp):
    x0 = np.array([50.0, 30.0, 1.0, 0.8, 0.1, 0.05])
    h = hold_plan(x0, 120.0, 60)
    assert h.success and h.status == "hold" and h.solver == "hold"
    assert h.x.shape == (61, 6) and h.u.shape == (60, 4) and h.commands.shape == (60, 4)
    np.testing.assert_allclose(h.x[:, 0:3], np.tile(x0[:3], (61, 1)))
    np.testing.assert_allclose(h.x[:, 3:6], 0.0)
    np.testing.assert_allclose(h.commands, 0.0)
    xc = np.array([0, 0, 0, 0, 0, 0, 0.3, -0.4])
    hc = hold_plan(xc, 250.0, 25)
    assert hc.command_names == ("f1", "f2", "f3", "alpha1", "alpha2")
    np.testing.assert_allclose(hc.commands[:, 3:5], np.tile([0.3, -0.4], (25, 1)))
    assert ocp.hold_plan(x0, t0=30.0).t[0] == 30.0
    with pytest.raises(PlannerConfigError, match="model"):
        hold_plan(np.zeros(7), 10.0, 5)


# ---------------------------------------------------------------------------------------------- other solvers
@pytest.mark.slow
def test_fatrop_matches_ipopt(ma, base):
    r = DockingOCP(ma, OCPSettings(solver="fatrop")).solve(X0, DOCK, polygon=BOX)
    assert r.success, r.status
    assert r.solver == "fatrop" and "fatrop" in r.linear_solver
    assert r.objective == pytest.approx(base.objective, rel=1e-5)
    np.testing.assert_allclose(r.x, base.x, atol=1e-2)


@pytest.mark.slow
def test_northern_clipper_converges_within_limits():
    nc = NorthernClipperModel()
    p = nc.params
    harbor = [[0.0, 0.0], [400.0, 0.0], [400.0, 300.0], [0.0, 300.0]]
    x0 = np.array([100.0, 200.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0])
    goal = (300.0, 150.0, 0.0)
    ocp = DockingOCP(nc, OCPSettings(horizon_s=250.0, intervals=25, max_iter=500))
    r = ocp.solve(x0, goal, polygon=harbor)
    assert r.success, r.status
    print(f"Northern Clipper T=250 N=25: {r.iterations} iterations, {r.solve_time_s:.2f} s")
    alpha = np.concatenate([r.x[:, 6:8], r.xc[:, :, 6:8].reshape(-1, 2)])
    assert np.all(alpha >= p.alpha_min - 1e-9) and np.all(alpha <= p.alpha_max + 1e-9)
    assert np.all(np.abs(r.u[:, 3:5]) <= p.alpha_rate_max + 1e-12)
    assert np.all(r.u[:, 0:3] >= p.f_min - 1e-9) and np.all(r.u[:, 0:3] <= p.f_max + 1e-9)
    np.testing.assert_allclose(np.diff(r.x[:, 6:8], axis=0), r.u[:, 3:5] * 10.0, atol=1e-6)
    np.testing.assert_allclose(r.commands[:, 3:5], r.x[1:, 6:8])
    assert r.slack_max < 1e-6 and excursion(nc, r.x, harbor) <= 1e-6
    d0 = math.dist(x0[:2], goal[:2])
    assert math.dist(r.x[-1, :2], goal[:2]) < 0.1 * d0


# ---------------------------------------------------------------------------------------------- parameter packing
def test_halfspace_packing_pads_and_applies_margin():
    from planner.ocp.problem import HalfSpaceConstraint

    c = HalfSpaceConstraint(max_rows=6, margin=0.5)
    p = c.pack(BOX)
    A, b = np.column_stack([p[0:6], p[6:12]]), p[12:18]
    np.testing.assert_allclose(np.linalg.norm(A[:4], axis=1), 1.0)
    np.testing.assert_allclose(b[:4], polygon_halfspaces(BOX)[1] - 0.5)
    np.testing.assert_array_equal(A[4:], 0.0)  # padding rows 0 p <= 1
    np.testing.assert_array_equal(b[4:], 1.0)


def test_ellipse_packing_accepts_all_forms():
    from types import SimpleNamespace

    from planner.ocp.problem import EllipseConstraint

    c = EllipseConstraint(max_count=3)
    roadmap_style = SimpleNamespace(center=np.array([5.0, 6.0]), semi_axes=np.array([3.0, 2.0]), angle=0.4)
    p = c.pack([Ellipse(1.0, 2.0, 3.0, 4.0), (7.0, 8.0, 2.0, 1.0, 0.1), roadmap_style]).reshape(6, 3)
    np.testing.assert_allclose(p[:, 0], [1, 2, 3, 4, 0, 1])
    np.testing.assert_allclose(p[:, 1], [7, 8, 2, 1, 0.1, 1])
    np.testing.assert_allclose(p[:, 2], [5, 6, 3, 2, 0.4, 1])
    assert c.pack(None).reshape(6, 3)[5].tolist() == [0, 0, 0]  # all slots inactive
    with pytest.raises(PlannerConfigError, match="max_ellipses=4"):
        c.pack([(0, 0, 1, 1)] * 4)
    with pytest.raises(PlannerConfigError, match="semi-axes"):
        Ellipse(0, 0, -1, 1)
