"""The rank presolve of cold Northern Clipper solves (``OCPSettings.rank_presolve``, issue 15).

A solve from a guess is made in two: without the rank penalty (rho = 0) from the guess pushed off its bounds, then
with it from that optimum, primal-dual. Checked here: the presolved plan is a converged plan within every bound and
no worse than the plain solve's (to 1 %: the problem is nonconvex, either may find another local optimum), the
presolve runs only from a guess and only for an objective with a rank penalty, and a failed presolve falls back to
the plain solve. Timing is never asserted (``python -m benchmarks.perf --only clipper`` measures it). ~1 s in all.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from planner.ocp.models import NorthernClipperModel
from planner.ocp.problem import (
    DockingOCP,
    OCPSettings,
    PseudoHuberObjective,
    QuadraticRankObjective,
    QuadraticWeights,
    _push_from_bounds,
    shift,
)

HARBOR = [[0.0, 0.0], [300.0, 0.0], [300.0, 200.0], [0.0, 200.0]]
X0 = np.array([200.0, 100.0, math.pi, 0.0, 0.0, 0.0, 0.0, 0.0])
GOAL = (120.0, 80.0, math.pi)
SETTINGS = OCPSettings(horizon_s=150.0, intervals=10, max_halfspaces=4, max_iter=500)


@pytest.fixture(scope="module")
def nc():
    return NorthernClipperModel()


@pytest.fixture(scope="module")
def ocps(nc):
    return {flag: DockingOCP(nc, dataclasses.replace(SETTINGS, rank_presolve=flag)) for flag in (False, True)}


@pytest.fixture(scope="module")
def plans(ocps):
    return {flag: ocp.solve(X0, GOAL, polygon=HARBOR) for flag, ocp in ocps.items()}


def count_calls(ocp, monkeypatch) -> list:
    calls = []
    original = ocp._call

    def spy(solver, args, w0):
        out = original(solver, args, w0)
        calls.append(out)
        return out

    monkeypatch.setattr(ocp, "_call", spy)
    return calls


def test_push_from_bounds_moves_only_what_sits_near_a_bound():
    lb = np.array([0.0, -1.0, 0.0, 2.0, -np.inf, -np.inf, 0.0])
    ub = np.array([1.0, 1.0, np.inf, 2.0, np.inf, 5.0, 10.0])
    w = np.array([0.0, 0.0, 0.1, 2.0, 7.0, 5.0, 3.0])
    out = _push_from_bounds(w, lb, ub, 0.5)
    # [0, 1] at 0: half the range; [-1, 1] at 0: already 1 from each bound; [0, inf) at 0.1: 0.5 (k max(1, |lb|));
    # fixed: stays; free: stays; (-inf, 5] at 5: 5 - 0.5 max(1, 5); [0, 10] at 3: more than 0.5 inside
    np.testing.assert_allclose(out, [0.5, 0.0, 0.5, 2.0, 7.0, 2.5, 3.0])


def test_only_an_objective_with_a_rank_penalty_is_presolved(ocps):
    assert not hasattr(PseudoHuberObjective(), "presolve_weights")
    assert QuadraticRankObjective(QuadraticWeights(rho=0.0)).presolve_weights() is None
    assert QuadraticRankObjective().presolve_weights().rho == 0.0
    assert ocps[True]._presolve_solver is not None and ocps[False]._presolve_solver is None


def test_the_presolved_plan_is_converged_within_the_bounds_and_as_good_as_the_plain_one(nc, plans):
    p = nc.params
    r, plain = plans[True], plans[False]
    assert r.success and plain.success, (r.status, plain.status)
    assert r.warm == "cold" and r.status == "Solve_Succeeded"
    assert np.all(r.u[:, 0:3] >= p.f_min - 1e-9) and np.all(r.u[:, 0:3] <= p.f_max + 1e-9)
    assert np.all(np.abs(r.u[:, 3:5]) <= p.alpha_rate_max + 1e-12)
    alpha = np.concatenate([r.x[:, 6:8], r.xc[:, :, 6:8].reshape(-1, 2)])
    assert np.all(alpha >= p.alpha_min - 1e-9) and np.all(alpha <= p.alpha_max + 1e-9)
    np.testing.assert_allclose(r.x[0], X0)
    assert r.slack_max < 1e-6
    # another local optimum of the same nonconvex problem may come out (here 0.4 % lower), never a much worse one
    assert r.objective <= plain.objective * 1.01
    assert math.dist(r.x[-1, :2], GOAL[:2]) < 0.1 * math.dist(X0[:2], GOAL[:2])


def test_the_presolve_runs_only_from_a_guess(ocps, plans, monkeypatch):
    ocp = ocps[True]
    calls = count_calls(ocp, monkeypatch)
    cold = ocp.solve(X0, GOAL, polygon=HARBOR)
    assert len(calls) == 2 and cold.iterations == calls[0][7] + calls[1][7]
    assert calls[0][3] < cold.objective  # the presolve's objective has no rank penalty
    calls.clear()
    again = ocp.solve(X0, GOAL, polygon=HARBOR, warm_start=plans[True])
    assert len(calls) == 1 and again.success and again.warm == "primal"
    calls.clear()
    replan = ocp.solve(plans[True].sample(15.0)[0], GOAL, polygon=HARBOR, warm_start=shift(plans[True], 15.0),
                       t0=15.0)
    assert len(calls) == 1 and replan.success and replan.warm == "primal"


def test_a_failed_presolve_falls_back_to_the_plain_solve(ocps, plans, monkeypatch):
    ocp = ocps[True]
    bad = QuadraticWeights()
    object.__setattr__(bad, "rho", math.nan)  # a presolve IPOPT cannot evaluate
    monkeypatch.setattr(ocp.objective, "presolve_weights", lambda weights=None: bad)
    calls = count_calls(ocp, monkeypatch)
    r = ocp.solve(X0, GOAL, polygon=HARBOR)
    assert len(calls) == 2 and not calls[0][4]
    assert r.success and "after a failed presolve" in r.status
    assert r.iterations == calls[0][7] + calls[1][7]
    assert r.objective == pytest.approx(plans[False].objective, rel=1e-9)
