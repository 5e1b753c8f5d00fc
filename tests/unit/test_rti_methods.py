"""Real-time iterations inside the planning methods (issue 15, ``[planner] solver = "rti"``): method B's OCP with its
obstacle ellipses plans from the road-map guess and replans by real-time iterations, its plans outside every ellipse;
a refused real-time iteration is a failed solve that leaves B's last plan in place; B docks in lockstep.

The problems are the shipped milliAmpere scenarios: ``milliampere_obstacles_closed_loop.toml`` (three obstacles) and
``milliampere_open_harbor.toml``; B replans every 10 s along its own plans, as ``benchmarks.perf`` does.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from messages.scenario import load_scenario
from planner.geometry.ellipses import _world_points
from planner.ocp.models import planning_model
from planner.ocp.rti import RTIDockingOCP
from planner.registry import make_method
from planner.world import Obstacle, World

ROOT = Path(__file__).resolve().parents[2]
OBSTACLES = ROOT / "scenarios" / "milliampere_obstacles_closed_loop.toml"
OPEN_HARBOR = ROOT / "scenarios" / "milliampere_open_harbor.toml"


def _setup(path: Path, method: str):
    sc = load_scenario(path)
    sc = dataclasses.replace(sc, planner=dataclasses.replace(sc.planner, method=method, solver="rti"))
    model = planning_model(sc.vessel.model)
    world = World(harbor=np.asarray(sc.harbor.polygon, float), dock=np.asarray(sc.dock.pose, float),
                  obstacles=tuple(Obstacle(i, np.asarray(o.polygon, float)) for i, o in enumerate(sc.obstacles)
                                  if o.kind == "known"))
    x0 = np.zeros(model.nx)
    x0[0:3], x0[3:6] = sc.start.pose, sc.start.velocity
    return sc, model, world, x0


def _along(method, world, x0, period: float, plans: int, after=None):
    """``plans`` plans every ``period`` s, each from the state the last successful plan reaches then (``after()``
    called after each)."""
    out, last = [], None
    x = x0
    for i in range(plans):
        t = i * period
        o = method.plan(t, x, world)
        out.append(o)
        if after is not None:
            after()
        if o.result.success:
            last = o.result
        x = last.sample(t + period)[0]
    return out


@pytest.fixture(scope="module")
def method_b():
    sc, model, world, x0 = _setup(OBSTACLES, "B")
    m = make_method(sc, model)
    return m, world, x0, float(sc.planner.period_s)


def test_method_b_plans_and_replans_by_real_time_iterations(method_b):
    """B's first plan from the road-map guess, its ellipses (the ones the guess comes near) linearised in the QP,
    settles by SQP (measured: 10 QPs and one more for the repair, 93-113 ms, against IPOPT's 70 061.9 objective
    70 062.7); the replans are one or two QPs; no plan's hull points enter an ellipse, at the boundaries or between."""
    m, world, x0, period = method_b
    m_ellipses = []
    outs = _along(m, world, x0, period, 3, lambda: m_ellipses.append(list(m.ellipses)))
    assert isinstance(m.ocp, RTIDockingOCP)
    first = outs[0].result
    assert first.success and first.solver == "rti", first.status
    assert outs[0].info["guess"] == "roadmap" and outs[0].info["ellipses_in_solve"] >= 1
    # settled by SQP, not IPOPT after it (30 iterations with the trust region held at 0.2 rad)
    again = outs[0].info["repairs"] + outs[0].info["ellipses_added"]
    assert first.iterations <= m.settings.rti_first_iterations + m.settings.rti_iterations * again
    for o in outs[1:]:
        assert o.result.success and o.result.status == "RTI_Step" and o.info["guess"] == "shifted", o.result.status
        assert o.result.iterations <= m.settings.rti_iterations + o.info["repairs"] + o.info["ellipses_added"]
    for o, ellipses in zip(outs, m_ellipses):
        # at the boundaries outside every (scaled) ellipse, in or out of the solve; between them outside the
        # clearance ellipse times the hull-chord factor (B's repair criterion)
        pts = _world_points(m.points, o.result.x[:, :3]).reshape(-1, 2)
        assert min(float(np.min(e.level(pts))) for e in ellipses) >= 1.0 - 1e-3
        assert not m._dips(o.result, m._statics(world), set())


def test_a_refused_real_time_iteration_of_method_b_is_a_failed_solve():
    """With a tolerance no step can meet, B's first plan is IPOPT's (after the SQP) and the replan's real-time
    iteration is refused: a failed solve (the planner process then keeps the last plan or holds), B keeps its last
    good plan and starts the next plan from the road-map guess again."""
    sc, model, world, x0 = _setup(OPEN_HARBOR, "B")
    m = make_method(sc, model)
    m.settings = dataclasses.replace(m.settings, rti_tol=1e-12, rti_first_fallback="shooting")
    first = m.plan(0.0, x0, world).result
    assert first.success and first.solver == "ipopt (shooting)", first.status
    out = m.plan(10.0, first.sample(10.0)[0], world)
    assert not out.result.success and out.result.status.startswith("rti_infeasible"), out.result.status
    assert m.previous is first and m.counts["solve_failures"] == 1
    assert m._guess_kind(20.0) == "roadmap"


@pytest.mark.integration
@pytest.mark.slow
def test_lockstep_docking_of_method_b_with_real_time_iterations(berth_run):
    """Method B through the obstacles harbor with every replan a real-time iteration: it docks, no solve failed
    (measured: 216.6 s, clearance 0.296 m, against IPOPT's 218.2 s, 0.295 m)."""
    from berth.testing import assert_docked, assert_no_collision

    r = berth_run(OBSTACLES, overrides={"planner": {"method": "B", "solver": "rti"}})
    assert r.exit_code == 0, r.failure
    assert_no_collision(r)
    assert_docked(r, position_m=0.5, heading_deg=5)
    s = r.summary
    assert s["docked"] and s["min_clearance_m"] >= 0.2
    assert s["planner"]["failures"] == 0 and "rti" in s["planner"]["solver"]
