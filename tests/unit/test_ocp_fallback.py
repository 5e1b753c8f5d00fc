"""fatrop with IPOPT behind it (``OCPSettings.fallback = "ipopt"``, scenario ``[planner] fallback_solver``): a
solve fatrop fails or leaves unconverged is made again by IPOPT from the same guess, and only a solve both fail
is reported as failed. On the milliAmpere docking OCP of ``scenarios/milliampere_obstacles_closed_loop.toml`` as
the direct method sets it up."""
from __future__ import annotations

import dataclasses

import pytest

from messages.scenario import ScenarioError, scenario_from_dict
from planner.base import ocp_settings
from planner.errors import PlannerConfigError
from planner.ocp.problem import DockingOCP, OCPSettings, shift

from test_ocp_warm_start import problem  # noqa: F401  (the one definition of the fixture)


@pytest.fixture(scope="module")
def reference(problem):
    model, base, x0, dock, region = problem
    res = DockingOCP(model, base).solve(x0, dock, polygon=region)
    assert res.success and res.solver == "ipopt"
    return res


def test_fatrop_alone_reaches_ipopts_optimum(problem, reference):
    model, base, x0, dock, region = problem
    ocp = DockingOCP(model, dataclasses.replace(base, solver="fatrop", fallback="ipopt"))
    res = ocp.solve(x0, dock, polygon=region)
    assert res.success and res.solver == "fatrop" and "fatrop" in res.linear_solver
    assert abs(res.objective - reference.objective) <= 1e-6 * abs(reference.objective)


def test_an_unconverged_fatrop_solve_is_finished_by_ipopt(problem, reference):
    model, base, x0, dock, region = problem
    ocp = DockingOCP(model, dataclasses.replace(base, solver="fatrop", fallback="ipopt", fallback_after=3))
    res = ocp.solve(x0, dock, polygon=region)
    assert res.success, res.status
    assert res.solver == "fatrop, then ipopt" and res.linear_solver == "mumps"
    assert "ipopt after fatrop" in res.status and res.iterations > 3
    assert abs(res.objective - reference.objective) <= 1e-6 * abs(reference.objective)
    # a replan from it: the fallback's multipliers are kept for the next primal-dual warm start
    assert res.lam_g is not None and res.lam_g.shape == (ocp.n_constraints,)


def test_without_the_fallback_the_failure_is_the_result(problem):
    model, base, x0, dock, region = problem
    ocp = DockingOCP(model, dataclasses.replace(base, solver="fatrop", max_iter=3))
    res = ocp.solve(x0, dock, polygon=region)
    assert not res.success and res.solver == "fatrop" and res.iterations <= 4  # fatrop counts iteration 0


def test_a_problem_both_fail_is_reported_as_failed(problem):
    model, base, x0, dock, region = problem
    st = dataclasses.replace(base, solver="fatrop", fallback="ipopt", warm_start="primal_dual", slack=False,
                             max_iter=300)
    ocp = DockingOCP(model, st)
    prev = ocp.solve(x0, dock, polygon=region)
    assert prev.success
    x = prev.sample(10.0)[0]
    far = [[x[0] - 60, -20], [x[0] - 40, -20], [x[0] - 40, 80], [x[0] - 60, 80]]  # 40 m behind the stern
    res = ocp.solve(x, dock, polygon=far, warm_start=shift(prev, 10.0), t0=10.0)
    assert not res.success
    assert res.solver == "fatrop, then ipopt" and "ipopt after fatrop" in res.status


def test_fallback_settings_are_checked():
    with pytest.raises(PlannerConfigError, match="fallback must be one of"):
        OCPSettings(solver="fatrop", fallback="fatrop")
    with pytest.raises(PlannerConfigError, match="needs another solver first"):
        OCPSettings(solver="ipopt", fallback="ipopt")
    with pytest.raises(PlannerConfigError, match="fallback_after"):
        OCPSettings(solver="fatrop", fallback="ipopt", fallback_after=0)


def test_the_scenario_key_is_validated_and_reaches_the_ocp():
    data = {"name": "fallback_key", "vessel": {"model": "milliampere"},
            "harbor": {"polygon": [[0, 0], [100, 0], [100, 60], [0, 60]]}, "start": {"pose": [80, 30, 3.14]},
            "dock": {"pose": [10, 30, 3.14]}, "planner": {"method": "direct", "fallback_solver": "mumps"}}
    with pytest.raises(ScenarioError, match=r"planner\.fallback_solver = 'mumps' is not one of 'none', 'ipopt'"):
        scenario_from_dict(data)
    data["planner"]["fallback_solver"] = "ipopt"
    data["planner"]["solver"] = "ipopt"
    with pytest.raises(ScenarioError, match="set planner.solver = 'fatrop'"):
        scenario_from_dict(data)
    data["planner"]["solver"] = "auto"
    assert ocp_settings(scenario_from_dict(data).planner, 4, vessel="milliampere").solver == "rti"  # auto: rti
    clipper = {**data, "vessel": {"model": "northern_clipper"},  # auto: ipopt for every Clipper method
               "harbor": {"polygon": [[0, 0], [600, 0], [600, 400], [0, 400]]},
               "start": {"pose": [400, 200, 3.14]}, "dock": {"pose": [100, 200, 3.14]},
               "planner": {**data["planner"], "method": "A"}}
    with pytest.raises(ScenarioError,
                       match=r"planner.solver = 'ipopt' \(what 'auto' means for method 'A' on the northern_clipper\)"):
        scenario_from_dict(clipper)
    data["planner"]["method"] = "direct"
    data["planner"]["solver"] = "fatrop"
    st = ocp_settings(scenario_from_dict(data).planner, 4)
    assert st.solver == "fatrop" and st.fallback == "ipopt"
