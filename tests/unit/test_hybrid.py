"""The hybrid method's switching (planner/hybrid.py), with stand-in methods whose outcomes are scripted: each
trigger switches from the current state, once, with an event naming the evidence; a hold while waiting is no
failure; the second method is built only when needed; and the number of switches is bounded."""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from planner.base import PlanningMethod, PlanOutcome
from planner.hybrid import HybridMethod, HybridSettings
from planner.ocp.models import planning_model
from planner.ocp.problem import hold_plan
from planner.world import World

MODEL = planning_model("milliampere")
WORLD = World(harbor=np.array([[0, 0], [100, 0], [100, 60], [0, 60]], dtype=float), dock=np.array([2.4, 30.0, 1.57]))


class Scripted(PlanningMethod):
    """A method whose outcome at each call is the next entry of ``script``: ok | fail | no_path | ellipses."""

    def __init__(self, name: str, script: list[str]):
        self.name = name
        self.script = list(script)
        self.calls: list[float] = []
        self.model, self.settings, self.previous = MODEL, None, None

    def plan(self, t, x0, world):
        self.calls.append(t)
        what = self.script.pop(0) if self.script else "ok"
        res = hold_plan(x0, 10.0, 5, MODEL, t0=t, status="Solve_Succeeded")
        events, info = [], {}
        if what == "fail":
            res = replace(res, success=False, status="Infeasible_Problem_Detected")
        elif what == "no_path":
            res = replace(res, status="no_path")
            events.append(("no_path", "no route", {}))
        elif what == "ellipses":
            info["ellipses_block_route"] = [3]
        return PlanOutcome(res, world.dock, events, info)


def hybrid(a_script, b_script, **opts):
    made = {}

    def factory(name, script):
        def build():
            made[name] = Scripted(name, script)
            return made[name]
        return build

    h = HybridMethod(MODEL, {"A": factory("A", a_script), "B": factory("B", b_script)},
                     HybridSettings(**{"stall_s": 60.0, "progress_m": 1.0, "hull_length_m": 5.0, **opts}))
    return h, made


def x_at(x: float) -> np.ndarray:
    return np.array([x, 30.0, 3.14, 0.0, 0.0, 0.0])


def test_a_first_and_b_only_when_needed():
    h, made = hybrid(["ok"] * 5, [])
    for k in range(5):
        out = h.plan(10.0 * k, x_at(80 - 10 * k), WORLD)
        assert out.result.success and out.info["hybrid_active"] == "A"
    assert "B" not in made and h.switches == []


@pytest.mark.parametrize("script, reason", [(["no_path"], "no_path"), (["fail", "fail"], "failed_solves"),
                                            (["ellipses"], "ellipses")])
def test_each_trigger_switches_once_from_the_current_state(script, reason):
    h, made = hybrid(["ok"] + script, [], first="A") if reason != "ellipses" else hybrid([], ["ok"] + script, first="B")
    first = h.active
    outs = [h.plan(10.0 * k, x_at(80 - 5 * k), WORLD) for k in range(len(script) + 1)]
    other = "B" if first == "A" else "A"
    assert [s["reason"] for s in h.switches] == [reason]
    switch = [e for e in outs[-1].events if e[0] == "method_switch"]
    assert len(switch) == 1 and f"{first} -> {other}" in switch[0][1]
    assert made[other].calls == [10.0 * len(script)]  # it planned at once, at the same instant
    assert outs[-1].info["hybrid_active"] == other and outs[-1].result.success


def test_one_failed_solve_or_a_wait_is_not_a_switch():
    h, _ = hybrid(["fail", "ok", "fail", "ok"], [])
    for k in range(4):
        h.plan(10.0 * k, x_at(80 - 5 * k), WORLD)
    assert h.switches == []


def test_no_progress_for_the_stall_time_switches_but_not_near_the_dock():
    h, made = hybrid(["ok"] * 20, ["ok"] * 20)
    for k in range(7):  # parked 40 m from the dock: a stall after 60 s
        h.plan(10.0 * k, x_at(42.0), WORLD)
    assert [s["reason"] for s in h.switches] == ["stall"] and h.switches[0]["at_s"] == 60.0
    h2, _ = hybrid(["ok"] * 20, [])
    for k in range(10):  # holding within the dock's tolerances is docking, not a stall
        h2.plan(10.0 * k, np.array([2.6, 30.1, 1.6, 0, 0, 0]), WORLD)
    assert h2.switches == []
    h3, _ = hybrid(["ok"] * 20, ["ok"] * 20)
    for k in range(7):  # 3.3 m from the dock but across it (A in clutter, issue 14): a stall
        h3.plan(10.0 * k, np.array([5.6, 30.0, 3.14, 0, 0, 0]), WORLD)
    assert [s["reason"] for s in h3.switches] == ["stall"]


def test_switches_are_bounded():
    h, _ = hybrid(["no_path"] * 10, ["no_path"] * 10, max_switches=3)
    for k in range(8):
        h.plan(10.0 * k, x_at(60.0 - k), WORLD)
    assert len(h.switches) == 3
    assert h.summary()["hybrid"]["switches"] == h.switches
