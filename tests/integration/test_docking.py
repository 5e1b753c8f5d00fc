"""Docking end to end: orchestrator + FMU, planner and controller as three processes over Zenoh."""
from __future__ import annotations

import numpy as np
import pytest

from _berth import ROOT, berth, read_recording, scalar_series, summary, trajectory, write_scenario

pytestmark = pytest.mark.integration

MILLI = ROOT / "scenarios" / "milliampere_open_harbor.toml"
CLIPPER = ROOT / "scenarios" / "clipper_open_harbor.toml"



@pytest.fixture(scope="module")
def milli_dock(fmu_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("dock") / "run"
    res = berth("run", MILLI, "--out", out, fmu_dir=fmu_dir)
    return out, res


@pytest.mark.slow
def test_milliampere_docks_closed_loop(milli_dock):
    out, res = milli_dock
    assert res.returncode == 0, res.stdout + res.stderr
    s = summary(out)
    assert s["docked"] and s["success"] and not s["collided"]
    assert s["min_clearance_m"] >= 0
    assert s["final_position_error_m"] < 0.5 and s["final_heading_error_deg"] < 5
    assert s["method"] == "direct" and s["dock_time_s"] > 0
    pl = s["planner"]
    assert pl["solves"] >= s["dock_time_s"] // 10 and pl["failures"] == 0
    assert pl["linear_solver"] == "mumps"
    assert pl["solve_time_s"]["median"] > 0 and pl["iterations"]["max"] >= 1
    pids = {p["role"]: p["pid"] for p in s["participants"]}
    assert set(pids) == {"orchestrator", "controller", "planner"} and len(set(pids.values())) == 3


@pytest.mark.slow
def test_docking_recording_has_plans_and_tracking(milli_dock):
    out, _ = milli_dock
    rec = read_recording(out / "recording.rrd")
    for entity in ("/world/plan/path", "/planner/solve/time_s", "/controller/tracking_error/x", "/world/vessel/hull"):
        assert entity in rec, f"{entity} missing"
    t, solve = scalar_series(rec, "/planner/solve/time_s")
    assert np.allclose(np.diff(t), 10.0) and np.all(solve > 0)
    # every plan comes from a planning instant (every 10 s of sim time)
    assert t[0] == 0.0


@pytest.mark.slow
def test_clipper_docks_open_loop(fmu_dir, tmp_path):
    out = tmp_path / "run"
    berth("run", CLIPPER, "--out", out, fmu_dir=fmu_dir, check_rc=0)
    s = summary(out)
    assert s["docked"] and not s["collided"] and s["min_clearance_m"] >= 0
    assert s["control"] == "open_loop"
    rec = read_recording(out / "recording.rrd")
    # open loop: the controller replays plans, it computes no DP forces
    assert "/controller/tau/X" not in rec and "/controller/commands/alpha1" in rec


def test_docking_runs_with_a_planner_are_deterministic(fmu_dir, tmp_path):
    outs = [tmp_path / f"r{i}" for i in range(2)]
    for out in outs:
        berth("run", MILLI, "--out", out, "--max-time", "25", fmu_dir=fmu_dir, check_rc=1)
    assert (outs[0] / "trajectory.csv").read_bytes() == (outs[1] / "trajectory.csv").read_bytes()
    assert summary(outs[0])["planner"]["solves"] == 3


def test_failed_solves_are_reported_and_the_vessel_holds(fmu_dir, tmp_path):
    scen = write_scenario(tmp_path / "fail.toml", MILLI, {"intervals = 60": "intervals = 60\nmax_iterations = 2"})
    out = tmp_path / "run"
    berth("run", scen, "--out", out, "--max-time", "30", fmu_dir=fmu_dir, check_rc=1)
    s = summary(out)
    pl = s["planner"]
    assert pl["solves"] == 3 and pl["failures"] == 3
    assert pl["fallbacks"]["hold"] >= 1
    failed = [e for e in s["events"] if e["kind"] == "solve_failed"]
    assert len(failed) == 3 and all(e["source"] == "planner" for e in failed)
    assert "Maximum_Iterations_Exceeded" in failed[0]["message"]
    traj = trajectory(out)
    xy = np.array([[float(r["x"]), float(r["y"])] for r in traj])
    assert np.max(np.hypot(*(xy - xy[0]).T)) < 1.0  # held where it was
    assert not s["docked"] and s["exit_reason"] == "time_limit"


def test_method_override_from_the_command_line(fmu_dir, tmp_path):
    station = ROOT / "scenarios" / "milliampere_station_keeping.toml"
    out = tmp_path / "run"
    berth("run", station, "--out", out, "--method", "direct", "--max-time", "5", fmu_dir=fmu_dir, check_rc=1)
    s = summary(out)
    assert s["method"] == "direct" and s["planner"]["solves"] == 1
