"""Method B's OCP with only the ellipses that can bind (issue 15, ``MethodBSettings.active_ellipses``): the same
plans' clearance as with every ellipse, an OCP sized to the ellipses in the solve, the ellipses a plan enters
added and re-solved, and obstacles far off the route costing nothing.

On the milliAmpere three-squares harbor of ``test_warmstart`` (method B, N = 60, T = 120 s) and the open harbor
with 10 small squares off the route that ``benchmarks.perf`` uses.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from benchmarks.perf import place_obstacles
from messages.scenario import load_scenario, scenario_from_dict
from planner.errors import PlannerConfigError
from planner.geometry.ellipses import _world_points
from planner.method_b.method import MethodB, MethodBSettings
from planner.ocp.models import planning_model
from planner.ocp.rti import RTIDockingOCP
from test_warmstart import OWN, world_of, x_at

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def ma():
    return planning_model("milliampere")


@pytest.fixture(scope="module")
def own():
    return scenario_from_dict(OWN, "tests/unit/test_ocp_active_ellipses.py")


def with_opts(mb: MethodB, **opts) -> MethodB:
    """``mb`` with other MethodBSettings, its OCP sized afresh (as ``from_scenario`` would have)."""
    mb.opts = dataclasses.replace(mb.opts, **opts)
    mb._want_shape = (mb._want_shape[0], 0 if mb.opts.active_ellipses else int(mb.settings.max_ellipses))
    mb._ocp, mb._ocp_shape = None, (0, 0)
    return mb


def least_level(mb: MethodB, res, per_interval: int = 20) -> float:
    ts = np.linspace(res.t[0], res.t[-1], per_interval * (len(res.t) - 1) + 1)
    pts = _world_points(mb.points, res.sample(ts)[:, :3]).reshape(-1, 2)
    return min(float(np.min(e.level(pts))) for e in mb.ellipses)


def plans(mb: MethodB, sc, n: int = 3):
    world = world_of(sc)
    x, out = x_at(sc.start.pose), []
    for i in range(n):
        o = mb.plan(10.0 * i, x, world)
        assert o.result.success, o.result.status
        out.append(o)
        x = o.result.sample(10.0 * (i + 1))[0]
    return out


def test_the_plans_keep_the_same_clearance_as_with_every_ellipse(ma, own):
    full = plans(with_opts(MethodB.from_scenario(own, ma), active_ellipses=False), own)
    mb = with_opts(MethodB.from_scenario(own, ma), active_ellipses=True)
    part = plans(mb, own)
    for a, b in zip(full, part):
        # the same optimum: the squares left out of a solve bind nowhere along it
        assert 1 <= b.info["ellipses_in_solve"] <= 3
        assert abs(a.result.objective - b.result.objective) <= 1e-6 * abs(a.result.objective)
    # hull points outside every ellipse at the boundary instants (what the OCP enforces)
    res = part[-1].result
    pts = _world_points(mb.points, res.x[1:, :3]).reshape(-1, 2)
    assert min(float(np.min(e.level(pts))) for e in mb.ellipses) >= 1.0 - 1e-6


def test_an_ellipse_the_plan_enters_is_added_and_the_plan_solved_again(ma, own):
    """With a near level barely above 1 the guess (the road map's route, which keeps clear of the ellipses)
    brings in none; the plan cuts the corners into them, and every one it enters is added until it enters none."""
    mb = with_opts(MethodB.from_scenario(own, ma), active_ellipses=True, near_level=1.0 + 1e-9)
    out = mb.plan(0.0, x_at(own.start.pose), world_of(own))
    assert out.result.success, out.result.status
    assert out.info["ellipses_added"] >= 1
    assert 1 <= out.info["ellipses_in_solve"] <= 3
    assert mb.ocp.settings.max_ellipses == out.info["ellipses_in_solve"]  # the OCP holds the ellipses in the solve
    assert out.result.iterations > 0
    # outside every ellipse at the boundary instants, as the OCP with all of them enforces, to its solver's
    # tolerance (IPOPT's 1e-6; real-time iterations, B's default, rti_tol on the scaled rows; between the instants
    # the plan is repaired as before, by growing the ellipses it dips into)
    tol = mb.ocp.settings.rti_tol if isinstance(mb.ocp, RTIDockingOCP) else 1e-6
    pts = _world_points(mb.points, out.result.x[1:, :3]).reshape(-1, 2)
    assert min(float(np.min(e.level(pts))) for e in mb.ellipses) >= 1.0 - tol


def test_obstacles_far_off_the_route_stay_out_of_the_ocp(ma):
    base = load_scenario(ROOT / "scenarios" / "milliampere_open_harbor.toml")
    sc = dataclasses.replace(base, planner=dataclasses.replace(base.planner, method="B"),
                             obstacles=place_obstacles(base, 10))
    mb = MethodB.from_scenario(sc, ma)
    assert mb.opts.active_ellipses  # the default
    out = plans(mb, sc, n=2)
    assert all(o.info["ellipses_in_solve"] == 0 for o in out)
    assert mb.ocp.settings.max_ellipses == 0
    assert least_level(mb, out[-1].result) >= 1.0


def test_near_level_is_checked():
    with pytest.raises(PlannerConfigError, match="near_level"):
        MethodBSettings(near_level=1.0)


@pytest.mark.slow
def test_a_solve_that_fails_with_part_of_the_ellipses_is_made_again_with_all_of_them(ma):
    """The seeded cluttered harbor 7 (``berth bench``, milliAmpere): with the 5 ellipses near the road map's guess
    IPOPT finds the first plan "infeasible" (then from rest too), where with all 18 the same guess solves (before
    the fallback, B never left the start there and ran into the time limit; with every ellipse it docked at
    203.9 s). The fallback makes that plan with every ellipse. B's default solver there is RTI (``solver = "auto"``,
    ``wait``), whose first plans that SQP does not settle are IPOPT's on the collocation NLP: with IPOPT on its own
    shooting NLP instead, every plan there failed (the vessel held at its start)."""
    from berth.api import resolve
    from berth.bench import generate, scenario
    from planner.registry import make_method

    sc = resolve(scenario(generate("milliampere", "cluttered", 7)), method="B")
    mb = make_method(sc, ma)
    assert isinstance(mb, MethodB) and mb.opts.active_ellipses
    assert isinstance(mb.ocp, RTIDockingOCP) and mb.ocp.settings.rti_first_fallback == "collocation"
    out = mb.plan(0.0, x_at(sc.start.pose), world_of(sc))
    assert out.result.success, out.result.status
    assert out.info["subset_failed"].startswith("5 of 18 ellipses")
    assert out.info["ellipses_in_solve"] == 18 and out.info["guess"] == "roadmap"
    assert "guess_failed" not in out.info
    # every one of the 18 ellipses holds where the OCP constrains it (the interval boundaries; between them B's own
    # repairs answer for the dips, as without the pruning)
    assert least_level(mb, out.result, per_interval=1) >= 1.0 - mb.ocp.settings.rti_tol  # RTI's tolerance
