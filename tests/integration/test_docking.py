"""Docking end to end: orchestrator + FMU, planner and controller as three processes over Zenoh."""
from __future__ import annotations

import numpy as np
import pytest

from berth.testing import assert_docked, assert_no_collision, assert_solves
from _berth import ROOT, explain, read_recording, run_once, scalar_series

pytestmark = pytest.mark.integration

MILLI = ROOT / "scenarios" / "milliampere_open_harbor.toml"
CLIPPER = ROOT / "scenarios" / "clipper_open_harbor.toml"



@pytest.fixture(scope="module")
def milli_dock(fmu_dir, tmp_path_factory):
    return run_once(tmp_path_factory.mktemp("dock"), MILLI, fmu_dir=fmu_dir)


@pytest.mark.slow
def test_milliampere_docks_closed_loop(milli_dock):
    r = milli_dock
    assert r.exit_code == 0, explain(r)
    assert_no_collision(r)
    assert_docked(r, position_m=0.5, heading_deg=5)
    assert_solves(r)
    s = r.summary
    assert s["docked"] and s["success"] and not s["collided"]
    assert s["min_clearance_m"] >= 0
    assert s["final_position_error_m"] < 0.5 and s["final_heading_error_deg"] < 5
    assert s["method"] == "direct" and s["dock_time_s"] > 0
    pl = s["planner"]
    assert pl["solves"] >= s["dock_time_s"] // 10 and pl["failures"] == 0
    # planner.solver = "auto": real-time iterations for the milliAmpere's direct method (RTI_BY_DEFAULT)
    assert pl["solver"] == ["rti"] and pl["linear_solver"] == "hpipm (QP)"
    assert pl["solve_time_s"]["median"] > 0 and pl["iterations"]["max"] >= 1
    pids = {p["role"]: p["pid"] for p in s["participants"]}
    assert set(pids) == {"orchestrator", "controller", "planner"} and len(set(pids.values())) == 3


@pytest.mark.slow
def test_docking_recording_has_plans_and_tracking(milli_dock):
    assert milli_dock.recording is not None, explain(milli_dock)
    rec = read_recording(milli_dock.recording)
    for entity in ("/world/plan/path", "/planner/solve/time_s", "/controller/tracking_error/x", "/world/vessel/hull"):
        assert entity in rec, f"{entity} missing"
    t, solve = scalar_series(rec, "/planner/solve/time_s")
    assert np.allclose(np.diff(t), 10.0) and np.all(solve > 0)
    # every plan comes from a planning instant (every 10 s of sim time)
    assert t[0] == 0.0


@pytest.mark.slow
def test_clipper_docks_open_loop(berth_run):
    r = berth_run(CLIPPER)
    assert r.exit_code == 0, explain(r)
    assert_no_collision(r)
    assert_docked(r)
    s = r.summary
    assert s["docked"] and not s["collided"] and s["min_clearance_m"] >= 0
    assert s["control"] == "open_loop"
    rec = read_recording(r.recording)
    # open loop: the controller replays plans, it computes no DP forces
    assert "/controller/tau/X" not in rec and "/controller/commands/alpha1" in rec


def test_docking_runs_with_a_planner_are_deterministic(berth_run):
    runs = [berth_run(MILLI, max_time_s=25) for _ in range(2)]
    for r in runs:
        assert r.exit_code == 1, explain(r)
    a, b = ((r.run_dir / "trajectory.csv").read_bytes() for r in runs)
    assert a == b
    assert runs[0].planner["solves"] == 3


def test_failed_solves_are_reported_and_the_vessel_holds(berth_run):
    r = berth_run(MILLI, max_time_s=30, overrides={"planner": {"max_iterations": 2}})
    assert r.exit_code == 1, explain(r)
    assert_no_collision(r)
    s = r.summary
    pl = s["planner"]
    assert pl["solves"] == 3 and pl["failures"] == 3
    assert pl["fallbacks"]["hold"] >= 1
    failed = r.events_of("solve_failed")
    assert len(failed) == 3 and all(e.source == "planner" for e in failed)
    assert "Maximum_Iterations_Exceeded" in failed[0].message
    xy = r.trajectory.eta[:, :2]
    assert np.max(np.hypot(*(xy - xy[0]).T)) < 1.0  # held where it was
    assert not s["docked"] and s["exit_reason"] == "time_limit"


def test_method_override_runs_the_planner(berth_run):
    station = ROOT / "scenarios" / "milliampere_station_keeping.toml"
    r = berth_run(station, method="direct", max_time_s=5)
    assert r.exit_code == 1, explain(r)
    s = r.summary
    assert s["method"] == "direct" and s["planner"]["solves"] == 1
