"""Partially known map and moving obstacles, end to end: sensor, planner, controller and plant over Zenoh."""
from __future__ import annotations

import pytest

from berth.testing import assert_docked, assert_no_collision
from _berth import ROOT, explain, read_recording

pytestmark = pytest.mark.integration

PARTIAL = ROOT / "scenarios" / "milliampere_partial_map.toml"


def test_detection_replans_and_runs_stay_deterministic(berth_run):
    runs = [berth_run(PARTIAL, max_time_s=45) for _ in range(2)]
    for r in runs:
        assert r.exit_code == 1, explain(r)
    assert (runs[0].run_dir / "trajectory.csv").read_bytes() == (runs[1].run_dir / "trajectory.csv").read_bytes()
    r = runs[0]
    assert_no_collision(r)
    s = r.summary
    assert {p["role"] for p in s["participants"]} == {"orchestrator", "controller", "planner", "sensor"}
    det = r.events_of("detection")
    hidden = [e for e in det if e.data["obstacle_kind"] == "hidden"]
    assert len(hidden) == 1 and hidden[0].source == "sensor"
    t_seen = hidden[0].t
    replans = [e for e in r.events_of("replan") if e.data.get("reason") == "detection"]
    assert replans and replans[0].t == t_seen  # replanned at the very instant, not at the next period
    assert t_seen % 10 != 0  # ... which is not a planning instant
    assert s["replans"]["reasons"]["detection"] >= 1 and s["detections"] >= 1
    rec = read_recording(r.recording)
    assert "/world/obstacles/moving/3" in rec  # the moving boat, at every step
    assert "/world/sensor/range" in rec


@pytest.mark.slow
@pytest.mark.parametrize("method", ["A", "B"])
def test_partial_map_docks_with_wait_and_faster_with_predict(berth_run, method):
    runs = {}
    for policy in ("wait", "predict"):
        r = berth_run(PARTIAL, method=method, dynamic_obstacles=policy)
        assert r.exit_code == 0, explain(r)
        assert_no_collision(r)
        assert_docked(r)
        s = runs[policy] = r.summary
        assert s["docked"] and s["success"] and not s["collided"] and s["min_clearance_m"] >= 0
        assert s["replans"]["reasons"].get("detection", 0) >= 1
        assert s["planner"]["dynamic_policy"] == policy
    assert runs["wait"]["waits"]["count"] >= 1 and runs["wait"]["waits"]["total_s"] > 0
    assert runs["predict"]["waits"]["count"] == 0
    assert runs["predict"]["dock_time_s"] < runs["wait"]["dock_time_s"]
