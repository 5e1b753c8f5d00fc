"""Real-time iterations (issue 15, ``[planner] solver = "rti"``, ``planner.ocp.rti.RTIDockingOCP``): iterated to
convergence they reach IPOPT's optimum of the same shooting NLP; one real-time iteration from a shifted converged
plan stays dynamically consistent to ``rti_tol`` and near that optimum; a QP that fails, or a step that leaves the
violation above the tolerance, is a failed solve; the settings and the scenario key are checked; a lockstep docking
run with it.

The problems are real: the milliAmpere docking OCP of ``scenarios/milliampere_open_harbor.toml`` as the direct
method sets it up (N = 60, T = 120 s, the harbor polygon), replanned 10, 30 and 60 s along the first plan.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from messages.scenario import ScenarioError, load_scenario, scenario_from_dict
from planner.base import ocp_settings
from planner.direct import obstacle_free_convex_set
from planner.errors import PlannerConfigError
from planner.ocp.models import planning_model
from planner.ocp.problem import DockingOCP, OCPSettings, shift
from planner.ocp.rti import RTIDockingOCP, docking_ocp

ROOT = Path(__file__).resolve().parents[2]
OPEN_HARBOR = ROOT / "scenarios" / "milliampere_open_harbor.toml"


@pytest.fixture(scope="module")
def problem():
    sc = load_scenario(OPEN_HARBOR)
    model = planning_model(sc.vessel.model)
    x0 = np.zeros(model.nx)
    x0[0:3] = sc.start.pose
    region = obstacle_free_convex_set(np.asarray(sc.harbor.polygon, float), [], x0[:2])
    base = dataclasses.replace(ocp_settings(sc.planner, len(sc.harbor.polygon)), solver="rti")
    return model, base, x0, np.asarray(sc.dock.pose, float), region


@pytest.fixture(scope="module")
def ocp(problem):
    model, base, *_ = problem
    return docking_ocp(model, base)


@pytest.fixture(scope="module")
def first(problem, ocp):
    """IPOPT's optimum of the first plan (the shooting NLP from the line guess)."""
    _, _, x0, dock, region = problem
    res = ocp.solve_ipopt(x0, dock, polygon=region)
    assert res.success and res.warm == "cold" and res.solver == "ipopt (shooting)"
    return res


def test_the_first_plan_is_sqp_when_it_settles_and_ipopt_otherwise(problem, ocp, first):
    """A plan with no previous plan: full-step SQP from the line guess, taken once the objective settles (measured:
    6 QPs with the widening heading trust region, 1.1e-5 above IPOPT's optimum, 31 ms of CPU against IPOPT's 166 ms;
    10 QPs, 2.8e-4 above, with the trust region held at 0.2 rad); with rti_first_iterations = 0, or
    when it does not settle within them, IPOPT's optimum."""
    model, base, x0, dock, region = problem
    res = ocp.solve(x0, dock, polygon=region)
    assert res.success and res.status == "SQP_Converged" and res.warm == "cold", res.status
    assert res.iterations <= base.rti_first_iterations
    assert _violation(ocp, res, region) <= base.rti_tol
    assert 0 <= res.objective - first.objective <= 1e-3 * first.objective + 1e-6
    few = docking_ocp(model, dataclasses.replace(base, rti_first_iterations=2, rti_first_fallback="shooting"))
    res = few.solve(x0, dock, polygon=region)
    assert res.success and res.solver == "ipopt (shooting)" and "after SQP unsettled after 2 QPs" in res.status
    assert res.objective == pytest.approx(first.objective, rel=1e-6)


def test_an_unsettled_first_plan_is_the_collocation_optimum_and_the_real_time_iterations_start_from_it(problem):
    """By default (``rti_first_fallback = "collocation"``) a first plan whose SQP does not settle is IPOPT's optimum
    of the collocation NLP, the plan ``solver = "ipopt"`` makes; the next replan, from that plan shifted, is a first
    plan of the RTI OCP that settles by SQP (a good guess), and the one after it a real-time iteration."""
    model, base, x0, dock, region = problem
    ocp = docking_ocp(model, dataclasses.replace(base, rti_first_iterations=2))
    ipopt = DockingOCP(model, dataclasses.replace(base, solver="ipopt")).solve(x0, dock, polygon=region)
    res = ocp.solve(x0, dock, polygon=region)
    assert res.success and res.solver == "ipopt" and "after SQP unsettled after 2 QPs" in res.status, res.status
    assert res.objective == pytest.approx(ipopt.objective, rel=1e-6)
    assert np.allclose(res.x, ipopt.x, atol=1e-6)
    assert res.iterations == 2 + ipopt.iterations
    again = docking_ocp(model, base)  # the same default settings with SQP allowed to settle
    nxt = again.solve(res.sample(10.0)[0], dock, polygon=region, warm_start=shift(res, 10.0), t0=10.0)
    assert nxt.success and nxt.solver == "rti" and nxt.status == "SQP_Converged", nxt.status
    third = again.solve(nxt.sample(20.0)[0], dock, polygon=region, warm_start=shift(nxt, 10.0), t0=20.0)
    assert third.success and third.status == "RTI_Step", third.status
    with pytest.raises(PlannerConfigError, match="rti_first_fallback"):
        dataclasses.replace(base, rti_first_fallback="fatrop")


def _violation(ocp, res, region):
    return ocp._violation(np.array(ocp._g(res.w, ocp.parameters(res.goal, None, polygon=region))).ravel())


@pytest.mark.parametrize("t", [30.0, 60.0])
def test_iterated_to_convergence_it_reaches_ipopts_optimum(problem, ocp, first, t):
    """Full-step SQP with the RTI's convex Hessian converges to IPOPT's optimum of the same NLP: measured, the
    objective to 6e-8 and 2e-7 (relative), the states to 2e-7 m and 5e-9 m, in <= 30 QPs."""
    _, _, _, dock, region = problem
    x, guess = first.sample(t)[0], shift(first, t)
    ref = ocp.solve_ipopt(x, dock, polygon=region, warm_start=guess, t0=t)
    assert ref.success
    it = ocp.iterate(x, dock, polygon=region, warm_start=guess, iterations=40, tol=1e-7, t0=t)
    assert it.success, it.status
    assert abs(it.objective - ref.objective) <= 1e-6 * abs(ref.objective)
    assert np.max(np.abs(it.x - ref.x)) < 1e-3
    assert np.max(np.abs(it.u - ref.u)) < 1e-1  # N, of a 600 N thruster


@pytest.mark.parametrize("t_prev", [0.0, 20.0, 50.0])
def test_one_real_time_iteration_from_a_shifted_plan_stays_feasible(problem, ocp, first, t_prev):
    """A replan 10 s (the scenario's period) after a converged plan, from it shifted, at the state it reaches there:
    one or two QPs, the NLP's rows violated by at most rti_tol (scaled: m, rad, m/s), the slack zero, the objective
    near IPOPT's re-optimised one (measured: 1e-4, 2e-4 and 3e-5 relative; violation 6e-3, 5e-3, 3e-3)."""
    _, base, _, dock, region = problem
    prev = first if t_prev == 0 else ocp.solve_ipopt(first.sample(t_prev)[0], dock, polygon=region,
                                                     warm_start=shift(first, t_prev), t0=t_prev)
    assert prev.success
    t = t_prev + 10.0
    x, guess = prev.sample(t)[0], shift(prev, 10.0)
    res = ocp.solve(x, dock, polygon=region, warm_start=guess, t0=t)
    assert res.success and res.status == "RTI_Step" and res.warm == "primal_dual", res.status
    assert 1 <= res.iterations <= base.rti_iterations
    assert _violation(ocp, res, region) <= base.rti_tol
    assert np.allclose(res.x[0], x) and res.slack_max < 1e-6
    ref = ocp.solve_ipopt(x, dock, polygon=region, warm_start=guess, t0=t)
    assert ref.success and abs(res.objective - ref.objective) <= 0.01 * ref.objective
    # The plan's thrust stays inside the discs the plant has (to the tolerance).
    f = res.u.reshape(-1, 2, 2)
    assert np.max(np.hypot(f[..., 0], f[..., 1])) <= problem[0].f_max * (1 + base.rti_tol)
    print(f"t={t}: {res.iterations} QP(s), violation {_violation(ocp, res, region):.2e}, objective gap "
          f"{(res.objective - ref.objective) / ref.objective:.2e}")


def test_a_shift_by_a_fraction_of_an_interval_makes_a_first_plan(problem, ocp, first):
    """The shifted plan's nodes fall between the old ones (its tail is not rolled out, its duals belong elsewhere):
    the replan is a first plan (SQP until it settles), not one real-time iteration."""
    _, base, _, dock, region = problem
    res = ocp.solve(first.sample(3.0)[0], dock, polygon=region, warm_start=shift(first, 3.0), t0=3.0)
    assert res.success and res.status == "SQP_Converged" and res.warm == "primal"
    assert _violation(ocp, res, region) <= base.rti_tol


def test_a_failed_qp_or_step_is_a_failed_solve(problem, ocp, first):
    """Hard walls and a polygon 40 m behind the stern, unreachable within the horizon's first intervals: the QP
    fails and the replan says so (the methods then keep the last plan or hold); with a tolerance no step can meet,
    the step is refused; with the IPOPT fallback IPOPT makes the replan instead. (Each OCP's first plans that do not
    settle by SQP are solved on its own shooting NLP, ``rti_first_fallback = "shooting"``, so that the replans
    continue its own plan: from a collocation plan a replan would be a first plan again.)"""
    model, base, _, dock, region = problem
    hard = docking_ocp(model, dataclasses.replace(base, slack=False, max_iter=50, rti_first_fallback="shooting"))
    prev = hard.solve(first.x[0], dock, polygon=region)
    assert prev.success
    x = prev.sample(10.0)[0]
    far = [[x[0] - 60, -20], [x[0] - 40, -20], [x[0] - 40, 80], [x[0] - 60, 80]]
    res = hard.solve(x, dock, polygon=far, warm_start=shift(prev, 10.0), t0=10.0)
    assert not res.success and res.status.startswith(("qp_failed", "rti_infeasible")), res.status

    strict = docking_ocp(model, dataclasses.replace(base, rti_tol=1e-12, rti_first_fallback="shooting"))
    prev = strict.solve(first.x[0], dock, polygon=region)
    res = strict.solve(prev.sample(10.0)[0], dock, polygon=region, warm_start=shift(prev, 10.0), t0=10.0)
    assert not res.success and res.status.startswith("rti_infeasible: constraint violation")
    assert res.iterations == base.rti_iterations

    fallback = docking_ocp(model, dataclasses.replace(base, rti_tol=1e-12, fallback="ipopt",
                                                             rti_first_fallback="shooting"))
    prev = fallback.solve(first.x[0], dock, polygon=region)
    res = fallback.solve(prev.sample(10.0)[0], dock, polygon=region, warm_start=shift(prev, 10.0), t0=10.0)
    assert res.success and res.solver == "rti, then ipopt" and "ipopt after rti: rti_infeasible" in res.status


def test_the_objective_hessian_is_made_convex(problem, ocp, first):
    """Every stage block of the QP's Hessian is positive semidefinite, although the heading penalty is not convex."""
    _, _, _, dock, region = problem
    p = ocp.parameters(first.goal, None, polygon=region)
    H = np.array(ocp._hessian(first.w, p).full())
    assert np.allclose(H, H.T)
    assert np.min(np.linalg.eigvalsh(H)) >= -1e-9
    N, nx, nu = ocp.settings.intervals, ocp.model.nx, ocp.model.nu
    raw = np.array(ocp._hess_stage(first.w[ocp._ix[:N]].T, first.w[ocp._iu].T, p)).reshape(nx + nu, N, nx + nu)
    assert np.min(np.linalg.eigvalsh(raw.transpose(1, 0, 2))) < 0  # what the projection is for


def test_rti_settings_are_checked(problem):
    model = problem[0]
    for kw, word in (({"rti_tol": 0.0}, "rti_tol"), ({"rti_iterations": 0}, "rti_iterations"),
                     ({"rk4_steps": 1.5}, "rk4_steps"), ({"rti_qp_solver": "gurobi"}, "rti_qp_solver"),
                     ({"rti_convexify": "flip"}, "rti_convexify"), ({"rti_heading_step": -1.0}, "rti_heading_step")):
        with pytest.raises(PlannerConfigError, match=word):
            OCPSettings(solver="rti", **kw)
    with pytest.raises(PlannerConfigError, match="docking_ocp"):
        DockingOCP(model, OCPSettings(solver="rti"))


def test_the_scenario_key_is_validated_and_reaches_the_ocp(problem):
    raw = load_scenario(OPEN_HARBOR)
    data = {"name": "rti_key", "vessel": {"model": "milliampere"},
            "harbor": {"polygon": [list(p) for p in raw.harbor.polygon]},
            "start": {"pose": list(raw.start.pose)}, "dock": {"pose": list(raw.dock.pose)},
            "planner": {"method": "direct", "solver": "sqp"}}
    with pytest.raises(ScenarioError, match=r"planner\.solver = 'sqp' is not one of 'auto', 'ipopt', 'fatrop', 'rti'"):
        scenario_from_dict(data)
    data["planner"]["solver"] = "rti"
    for method in ("direct", "A", "B", "hybrid"):
        data["planner"]["method"] = method
        assert ocp_settings(scenario_from_dict(data).planner, 4).solver == "rti"
    model, base, *_ = problem
    assert isinstance(docking_ocp(model, dataclasses.replace(base, solver="ipopt")), DockingOCP)
    assert isinstance(docking_ocp(model, dataclasses.replace(base, solver="rti")), RTIDockingOCP)
    assert not isinstance(docking_ocp(model, dataclasses.replace(base, solver="ipopt")), RTIDockingOCP)


def test_auto_is_rti_where_it_was_measured_to_dock_as_ipopt_does_and_ipopt_elsewhere():
    """``planner.solver = "auto"`` (the default): RTI for the milliAmpere's methods and moving-obstacle policies in
    ``RTI_BY_DEFAULT`` (direct, A, B and the hybrid, with either moving-obstacle policy), IPOPT for every Northern
    Clipper method; a value given is kept. The methods read it where they build their OCPs
    (``ocp_settings(..., vessel=)``)."""
    from messages.scenario import PlannerConfig, solver_for
    from planner.registry import make_method
    from planner.ocp.models import planning_model

    auto = PlannerConfig(method="direct")
    assert auto.solver == "auto"
    assert solver_for(auto, "milliampere") == "rti"
    assert solver_for(dataclasses.replace(auto, method="A"), "milliampere") == "rti"
    assert solver_for(dataclasses.replace(auto, method="A", dynamic_obstacles="predict"), "milliampere") == "rti"
    assert solver_for(dataclasses.replace(auto, method="B"), "milliampere") == "rti"
    assert solver_for(dataclasses.replace(auto, method="B", dynamic_obstacles="predict"), "milliampere") == "rti"
    assert solver_for(dataclasses.replace(auto, dynamic_obstacles="predict"), "milliampere") == "rti"
    assert solver_for(dataclasses.replace(auto, method="hybrid"), "milliampere") == "rti"
    assert solver_for(dataclasses.replace(auto, method="A"), "northern_clipper") == "ipopt"
    assert solver_for(auto, "northern_clipper") == "ipopt" and solver_for(auto, "") == "ipopt"
    for given in ("ipopt", "fatrop", "rti"):
        assert solver_for(dataclasses.replace(auto, solver=given, method="B"), "northern_clipper") == given
    sc = load_scenario(OPEN_HARBOR)
    assert sc.planner.solver == "auto"
    assert isinstance(make_method(sc, planning_model(sc.vessel.model)).ocp, RTIDockingOCP)
    ipopt = dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, solver="ipopt"))
    assert not isinstance(make_method(ipopt, planning_model(sc.vessel.model)).ocp, RTIDockingOCP)


@pytest.mark.integration
@pytest.mark.slow
def test_lockstep_docking_with_real_time_iterations(berth_run):
    """Orchestrator, FMU, planner and controller as processes: the milliAmpere docks with every replan a real-time
    iteration, none failed (measured: 203.0 s against IPOPT's 203.1 s, clearance 0.297 m both)."""
    from berth.testing import assert_docked, assert_no_collision

    r = berth_run(OPEN_HARBOR, overrides={"planner": {"solver": "rti"}})
    assert r.exit_code == 0, r.failure
    assert_no_collision(r)
    assert_docked(r, position_m=0.5, heading_deg=5)
    s = r.summary
    assert s["docked"] and s["min_clearance_m"] >= 0.2
    assert s["planner"]["failures"] == 0 and s["planner"]["solves"] >= 3
    assert "rti" in s["planner"]["solver"]


@pytest.mark.integration
@pytest.mark.slow
def test_lockstep_docking_of_method_a_with_real_time_iterations(berth_run):
    """Method A's legs through the obstacles harbor, each leg's first plan by SQP (or IPOPT), its replans real-time
    iterations: it docks (measured: 245.8 s against IPOPT's 245.5 s, clearance 0.308 m both)."""
    from berth.testing import assert_docked, assert_no_collision

    r = berth_run(ROOT / "scenarios" / "milliampere_obstacles_closed_loop.toml",
                  overrides={"planner": {"method": "A", "solver": "rti"}})
    assert r.exit_code == 0, r.failure
    assert_no_collision(r)
    assert_docked(r, position_m=0.5, heading_deg=5)
    s = r.summary
    assert s["docked"] and s["min_clearance_m"] >= 0.2
    assert s["planner"]["failures"] == 0 and s["planner"]["switches"] >= 1
    assert "rti" in s["planner"]["solver"]
