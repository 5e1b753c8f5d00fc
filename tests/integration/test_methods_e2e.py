"""Methods A and B end to end on the obstacle scenarios, against the direct baseline."""
from __future__ import annotations

import pytest

from berth.testing import assert_docked, assert_no_collision, assert_solves
from _berth import ROOT, explain, read_recording

pytestmark = [pytest.mark.integration, pytest.mark.slow]

S = ROOT / "scenarios"



def _run(berth_run, scenario, *, rc, **changes):
    r = berth_run(S / scenario, **changes)
    assert r.exit_code == rc, explain(r)
    return r, r.summary


def _safe_dock(r):
    assert_no_collision(r)
    assert_docked(r, position_m=0.5, heading_deg=5)
    s = r.summary
    assert s["docked"] and s["success"], s["exit_reason"]
    assert not s["collided"] and s["min_clearance_m"] >= 0
    assert s["final_position_error_m"] < 0.5 and s["final_heading_error_deg"] < 5


@pytest.mark.parametrize("method", ["A", "B"])
def test_milliampere_docks_around_obstacles(berth_run, method):
    r, s = _run(berth_run, "milliampere_obstacles_closed_loop.toml", method=method, rc=0)
    _safe_dock(r)
    assert_solves(r)
    assert s["method"] == method and s["planner"]["failures"] == 0
    rec = read_recording(r.recording)
    if method == "A":
        assert s["planner"]["waypoints"] >= 2 and s["planner"]["regions"] >= 3
        assert r.events_of("waypoint_switch")
        assert any(k.startswith("/world/method_a/") for k in rec)
    else:
        assert s["planner"]["roadmap_nodes"] > 10 and s["planner"]["waypoints"] >= 2
        assert any(k.startswith("/world/method_b/") for k in rec)


def test_direct_method_stops_in_front_of_the_obstacles(berth_run):
    r, s = _run(berth_run, "milliampere_obstacles_closed_loop.toml", method="direct", max_time_s=200, rc=1)
    assert_no_collision(r)
    assert not s["docked"] and s["exit_reason"] == "time_limit"
    assert not s["collided"]
    assert s["final_position_error_m"] > 10  # held in its convex set, far from the dock


@pytest.mark.parametrize("method", ["A", "B"])
def test_clipper_docks_open_loop_around_obstacles(berth_run, method):
    r, s = _run(berth_run, "clipper_obstacles_open_loop.toml", method=method, rc=0)
    _safe_dock(r)
    assert s["control"] == "open_loop"


def test_narrow_overlaps_block_method_a_but_not_b(berth_run):
    _, a = _run(berth_run, "limitation_narrow_overlap.toml", method="A", max_time_s=60, rc=1)
    assert not a["docked"]
    assert any(e["kind"] == "no_path" for e in a["events"])
    assert a["planner"]["no_path_plans"] >= 1
    b, _ = _run(berth_run, "limitation_narrow_overlap.toml", method="B", rc=0)
    _safe_dock(b)
