"""Partially known map and moving obstacles, end to end: sensor, planner, controller and plant over Zenoh."""
from __future__ import annotations

import pytest

from _berth import ROOT, berth, read_recording, summary

pytestmark = pytest.mark.integration

PARTIAL = ROOT / "scenarios" / "milliampere_partial_map.toml"


def test_detection_replans_and_runs_stay_deterministic(fmu_dir, tmp_path):
    outs = [tmp_path / f"r{i}" for i in range(2)]
    for out in outs:
        berth("run", PARTIAL, "--out", out, "--max-time", "45", fmu_dir=fmu_dir, check_rc=1)
    assert (outs[0] / "trajectory.csv").read_bytes() == (outs[1] / "trajectory.csv").read_bytes()
    s = summary(outs[0])
    assert {p["role"] for p in s["participants"]} == {"orchestrator", "controller", "planner", "sensor"}
    det = [e for e in s["events"] if e["kind"] == "detection"]
    hidden = [e for e in det if e["data"]["obstacle_kind"] == "hidden"]
    assert len(hidden) == 1 and hidden[0]["source"] == "sensor"
    t_seen = hidden[0]["t"]
    replans = [e for e in s["events"] if e["kind"] == "replan" and e["data"].get("reason") == "detection"]
    assert replans and replans[0]["t"] == t_seen  # replanned at the very instant, not at the next period
    assert t_seen % 10 != 0  # ... which is not a planning instant
    assert s["replans"]["reasons"]["detection"] >= 1 and s["detections"] >= 1
    rec = read_recording(outs[0] / "recording.rrd")
    assert "/world/obstacles/3" in rec  # the moving boat, at every step
    assert "/world/sensor/range" in rec


@pytest.mark.slow
@pytest.mark.parametrize("method", ["A", "B"])
def test_partial_map_docks_with_wait_and_faster_with_predict(fmu_dir, tmp_path, method):
    runs = {}
    for policy in ("wait", "predict"):
        out = tmp_path / policy
        berth("run", PARTIAL, "--method", method, "--dynamic-obstacles", policy, "--out", out,
              fmu_dir=fmu_dir, check_rc=0)
        s = runs[policy] = summary(out)
        assert s["docked"] and s["success"] and not s["collided"] and s["min_clearance_m"] >= 0
        assert s["replans"]["reasons"].get("detection", 0) >= 1
        assert s["planner"]["dynamic_policy"] == policy
    assert runs["wait"]["waits"]["count"] >= 1 and runs["wait"]["waits"]["total_s"] > 0
    assert runs["predict"]["waits"]["count"] == 0
    assert runs["predict"]["dock_time_s"] < runs["wait"]["dock_time_s"]
