"""Methods A and B end to end on the obstacle scenarios, against the direct baseline."""
from __future__ import annotations

import pytest

from _berth import ROOT, berth, read_recording, summary

pytestmark = [pytest.mark.integration, pytest.mark.slow]

S = ROOT / "scenarios"



def _run(fmu_dir, tmp_path, scenario, *args, rc):
    out = tmp_path / "run"
    berth("run", S / scenario, "--out", out, *args, fmu_dir=fmu_dir, check_rc=rc)
    return out, summary(out)


def _safe_dock(s):
    assert s["docked"] and s["success"], s["exit_reason"]
    assert not s["collided"] and s["min_clearance_m"] >= 0
    assert s["final_position_error_m"] < 0.5 and s["final_heading_error_deg"] < 5


@pytest.mark.parametrize("method", ["A", "B"])
def test_milliampere_docks_around_obstacles(fmu_dir, tmp_path, method):
    out, s = _run(fmu_dir, tmp_path, "milliampere_obstacles_closed_loop.toml", "--method", method, rc=0)
    _safe_dock(s)
    assert s["method"] == method and s["planner"]["failures"] == 0
    rec = read_recording(out / "recording.rrd")
    if method == "A":
        assert s["planner"]["waypoints"] >= 2 and s["planner"]["regions"] >= 3
        assert any(e["kind"] == "waypoint_switch" for e in s["events"])
        assert any(k.startswith("/world/method_a/") for k in rec)
    else:
        assert s["planner"]["roadmap_nodes"] > 10 and s["planner"]["waypoints"] >= 2
        assert any(k.startswith("/world/method_b/") for k in rec)


def test_direct_method_stops_in_front_of_the_obstacles(fmu_dir, tmp_path):
    _, s = _run(fmu_dir, tmp_path, "milliampere_obstacles_closed_loop.toml", "--method", "direct",
                "--max-time", "200", rc=1)
    assert not s["docked"] and s["exit_reason"] == "time_limit"
    assert not s["collided"]
    assert s["final_position_error_m"] > 10  # held in its convex set, far from the dock


@pytest.mark.parametrize("method", ["A", "B"])
def test_clipper_docks_open_loop_around_obstacles(fmu_dir, tmp_path, method):
    _, s = _run(fmu_dir, tmp_path, "clipper_obstacles_open_loop.toml", "--method", method, rc=0)
    _safe_dock(s)
    assert s["control"] == "open_loop"


def test_narrow_overlaps_block_method_a_but_not_b(fmu_dir, tmp_path):
    _, a = _run(fmu_dir, tmp_path / "a", "limitation_narrow_overlap.toml", "--method", "A", "--max-time", "60", rc=1)
    assert not a["docked"]
    assert any(e["kind"] == "no_path" for e in a["events"])
    assert a["planner"]["no_path_plans"] >= 1
    _, b = _run(fmu_dir, tmp_path / "b", "limitation_narrow_overlap.toml", "--method", "B", rc=0)
    _safe_dock(b)
