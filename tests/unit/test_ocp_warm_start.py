"""The primal-dual warm start of replans (issue 15, ``OCPSettings.warm_start = "primal_dual"``, scenario key
``[planner] warm_start``): the same optimum as the primal warm start, fewer iterations, a failure still reported
as one, the shift of the multipliers by whole intervals only, and a lockstep docking run with it.

The problems are real: the milliAmpere docking OCP of ``scenarios/milliampere_obstacles_closed_loop.toml`` as the
direct method sets it up (N = 60, T = 120 s, its obstacle-free convex set), replanned every 10 s from the state
the previous plan reaches there.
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

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "milliampere_obstacles_closed_loop.toml"
OPEN_HARBOR = ROOT / "scenarios" / "milliampere_open_harbor.toml"


@pytest.fixture(scope="module")
def problem():
    sc = load_scenario(SCENARIO)
    model = planning_model(sc.vessel.model)
    x0 = np.zeros(model.nx)
    x0[0:3] = sc.start.pose
    obstacles = [np.asarray(o.polygon, float) for o in sc.obstacles]
    region = obstacle_free_convex_set(np.asarray(sc.harbor.polygon, float), obstacles, x0[:2])
    base = ocp_settings(sc.planner, len(sc.harbor.polygon) + len(obstacles))
    return model, base, x0, np.asarray(sc.dock.pose, float), region


@pytest.fixture(scope="module")
def ocps(problem):
    model, base, *_ = problem
    return {w: DockingOCP(model, dataclasses.replace(base, warm_start=w)) for w in ("primal", "primal_dual")}


@pytest.fixture(scope="module")
def replans(problem, ocps):
    """Three replans 10 s apart along the plans, each solved by both OCPs from the same shifted primal guess."""
    _, _, x0, dock, region = problem
    first = ocps["primal"].solve(x0, dock, polygon=region)
    assert first.success and first.warm == "cold"
    out = []
    prev = {w: first for w in ocps}
    for i in range(1, 4):
        t = 10.0 * i
        x = prev["primal"].sample(t)[0]
        step = {}
        for w, ocp in ocps.items():
            step[w] = ocp.solve(x, dock, polygon=region, warm_start=shift(prev[w], t - prev[w].t[0]), t0=t)
        prev = step
        out.append(step)
    return out


def test_primal_dual_reaches_the_same_optimum(replans):
    for step in replans:
        a, b = step["primal"], step["primal_dual"]
        assert a.success and b.success, (a.status, b.status)
        assert b.warm == "primal_dual" and a.warm == "primal"
        assert abs(a.objective - b.objective) <= 1e-6 * abs(a.objective)
        assert np.max(np.abs(a.x[:, :2] - b.x[:, :2])) < 0.05  # m, along the whole plan
        assert np.max(np.abs(a.u - b.u)) < 0.05 * np.max(np.abs(a.u))


def test_primal_dual_warm_start_cuts_iterations(replans):
    primal = [s["primal"].iterations for s in replans]
    dual = [s["primal_dual"].iterations for s in replans]
    # measured 16-26 against 9-13 (IPOPT, MUMPS)
    assert sum(dual) < 0.8 * sum(primal), (primal, dual)


def test_the_row_multipliers_move_with_the_shift(problem, ocps, replans):
    """The shifted multipliers are the next optimum's, nearly: much nearer than the unshifted ones."""
    ocp = ocps["primal_dual"]
    prev, nxt = replans[0]["primal_dual"], replans[1]["primal_dual"]
    lam_x, lam_g = ocp._dual_guess(shift(prev, 10.0))
    assert not np.any(lam_x)  # the bound multipliers start afresh
    err_shifted = np.linalg.norm(lam_g - nxt.lam_g)
    err_unshifted = np.linalg.norm(prev.lam_g - nxt.lam_g)
    assert err_shifted < 0.3 * err_unshifted, (err_shifted, err_unshifted)


def test_a_fractional_shift_starts_the_duals_cold(problem, ocps, replans):
    _, _, _, dock, region = problem
    ocp = ocps["primal_dual"]
    prev = replans[0]["primal_dual"]
    guess = shift(prev, 3.0)  # h = 2 s: 1.5 intervals
    assert ocp._dual_guess(guess) is None
    res = ocp.solve(prev.sample(prev.t[0] + 3.0)[0], dock, polygon=region, warm_start=guess, t0=prev.t[0] + 3.0)
    assert res.success and res.warm == "primal"


def test_an_infeasible_warm_started_replan_is_reported_as_failed(problem, replans):
    """Hard walls and a polygon the vessel cannot reach within the first interval: the warm-start solver must
    say it failed (the methods then fall back to the last plan or a hold), not return a plan through the wall."""
    model, base, _, dock, region = problem
    hard = DockingOCP(model, dataclasses.replace(base, warm_start="primal_dual", slack=False, max_iter=300))
    prev = hard.solve(replans[0]["primal"].x[0], dock, polygon=region)
    assert prev.success
    x = prev.sample(10.0)[0]
    far = [[x[0] - 60, -20], [x[0] - 40, -20], [x[0] - 40, 80], [x[0] - 60, 80]]  # 40 m behind the stern
    res = hard.solve(x, dock, polygon=far, warm_start=shift(prev, 10.0), t0=10.0)
    assert res.warm == "primal_dual"
    assert not res.success and res.status != "Solve_Succeeded"


def test_warm_start_settings_are_checked():
    with pytest.raises(PlannerConfigError, match="warm_start"):
        OCPSettings(warm_start="dual")
    with pytest.raises(PlannerConfigError, match="warm_mu_init"):
        OCPSettings(warm_mu_init=0.0)


def test_the_scenario_key_is_validated_and_reaches_the_ocp():
    raw = load_scenario(OPEN_HARBOR)
    data = {"name": "warm_start_key", "vessel": {"model": "milliampere"}, "harbor": {"polygon": [list(p) for p in raw.harbor.polygon]},
            "start": {"pose": list(raw.start.pose)}, "dock": {"pose": list(raw.dock.pose)},
            "planner": {"method": "direct", "warm_start": "duals"}}
    with pytest.raises(ScenarioError,
                       match=r"planner\.warm_start = 'duals' is not one of 'auto', 'primal', 'primal_dual'"):
        scenario_from_dict(data)
    data["planner"]["warm_start"] = "primal"
    sc = scenario_from_dict(data)
    assert ocp_settings(sc.planner, 4).warm_start == "primal"
    data["planner"].pop("warm_start")  # auto: primal-dual for direct, primal for A and B
    assert ocp_settings(scenario_from_dict(data).planner, 4).warm_start == "primal_dual"
    for method in ("A", "B"):
        data["planner"]["method"] = method
        assert ocp_settings(scenario_from_dict(data).planner, 4).warm_start == "primal"


@pytest.mark.integration
@pytest.mark.slow
def test_lockstep_docking_with_the_primal_dual_warm_start(berth_run):
    """Orchestrator, FMU, planner and controller as processes: the milliAmpere docks with every replan
    warm-started primal-dual, and no solve fails."""
    from berth.testing import assert_docked, assert_no_collision

    r = berth_run(OPEN_HARBOR, overrides={"planner": {"warm_start": "primal_dual"}})  # direct: also the default
    assert r.exit_code == 0, r.failure
    assert_no_collision(r)
    assert_docked(r, position_m=0.5, heading_deg=5)
    s = r.summary
    assert s["docked"] and s["min_clearance_m"] >= 0
    assert s["planner"]["failures"] == 0 and s["planner"]["solves"] >= 3
