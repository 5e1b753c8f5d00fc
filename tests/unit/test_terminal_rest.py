"""``planner.terminal``: a plan executed to its end ends at rest; the hybrid's stall window in sim time."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from messages.errors import ScenarioError
from messages.scenario import load_scenario, scenario_from_dict, scenario_to_dict
from planner.base import ocp_settings, terminal_rest
from planner.ocp.models import planning_model
from planner.ocp.problem import DockingOCP, OCPSettings
from planner.registry import hybrid_settings

SCENARIOS = Path(__file__).resolve().parents[2] / "scenarios"
SQUARE = np.array([[0.0, 0.0], [300.0, 0.0], [300.0, 60.0], [0.0, 60.0]])


@pytest.mark.parametrize("terminal,period,horizon,rest", [
    ("auto", 250.0, 250.0, True), ("auto", 10.0, 120.0, False), ("rest", 10.0, 120.0, True),
    ("free", 250.0, 250.0, False)])
def test_terminal_rest_follows_the_key_and_auto_follows_period_and_horizon(terminal, period, horizon, rest):
    sc = load_scenario(SCENARIOS / "milliampere_open_harbor.toml")
    cfg = replace(sc.planner, terminal=terminal, period_s=period, horizon_s=horizon)
    assert terminal_rest(cfg) is rest
    assert ocp_settings(cfg, 4).terminal_rest is rest


def test_shipped_scenarios_terminal_conditions():
    assert load_scenario(SCENARIOS / "clipper_obstacles_open_loop.toml").planner.terminal == "auto"
    assert terminal_rest(load_scenario(SCENARIOS / "clipper_obstacles_open_loop.toml").planner)
    assert not terminal_rest(load_scenario(SCENARIOS / "milliampere_open_harbor.toml").planner)


def test_a_bad_terminal_value_names_the_key_and_the_choices():
    d = scenario_to_dict(load_scenario(SCENARIOS / "milliampere_open_harbor.toml"))
    d["planner"]["terminal"] = "stop"
    with pytest.raises(ScenarioError, match=r"planner\.terminal = 'stop' is not one of 'auto', 'rest', 'free'"):
        scenario_from_dict(d, "x.toml")


def test_a_plan_with_terminal_rest_ends_at_rest_where_a_free_one_does_not():
    model = planning_model("milliampere")
    x0 = np.array([10.0, 30.0, 0.0, 1.0, 0.0, 0.0])  # under way at 1 m/s towards a goal 240 m ahead
    goal = np.array([250.0, 30.0, 0.0])
    ends = {}
    for rest in (False, True):
        ocp = DockingOCP(model, OCPSettings(horizon_s=20.0, intervals=10, max_halfspaces=4, terminal_rest=rest))
        res = ocp.solve(x0, goal, polygon=SQUARE)
        assert res.success, res.status
        ends[rest] = np.abs(res.nu[-1])
    assert np.max(ends[True]) < 1e-6
    assert ends[False][0] > 0.3


def test_the_hybrid_stall_window_is_60_s_or_two_planning_periods():
    ma = load_scenario(SCENARIOS / "milliampere_open_harbor.toml")
    nc = load_scenario(SCENARIOS / "clipper_obstacles_open_loop.toml")
    assert hybrid_settings(ma).stall_s == 60.0
    assert hybrid_settings(nc).stall_s == 500.0
