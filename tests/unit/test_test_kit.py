"""The test kit without processes: scenario overrides and plant files (berth.api), results read from a run
folder, and what the assertions (berth.testing) say about a crafted trajectory."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from berth.api import (Plant, RunResult, RunSetupError, Trajectory, read_resolved, resolve, run,
                       shipped_scenarios)
from berth.testing import (assert_docked, assert_no_collision, assert_reached, assert_solves, cases,
                           clearance)
from messages.errors import ScenarioError
from messages.scenario import load_scenario, scenario_to_dict

ROOT = Path(__file__).resolve().parents[2]
OBSTACLES = ROOT / "scenarios" / "milliampere_obstacles_closed_loop.toml"
OPEN = ROOT / "scenarios" / "milliampere_open_harbor.toml"


# -- scenarios and plants ---------------------------------------------------------------------------------
def test_overrides_in_code_are_applied_and_validated():
    sc = resolve(OPEN, method="A", current=(0.2, 90.0), max_time_s=42.0, plant_place="process",
                 overrides={"planner": {"max_solve_time_s": 5.0}})
    assert (sc.planner.method, sc.planner.max_solve_time_s) == ("A", 5.0)
    assert (sc.environment.current_speed, sc.environment.current_direction_deg) == (0.2, 90.0)
    assert (sc.run.max_time_s, sc.run.plant) == (42.0, "process")
    assert sc.source == str(OPEN)


def test_a_bad_override_raises_the_scenario_error_naming_the_key():
    with pytest.raises(ScenarioError, match=r"planner\.method"):
        resolve(OPEN, method="Z")
    with pytest.raises(ScenarioError, match=r"run\.max_time_s"):
        resolve(OPEN, overrides={"run": {"max_time_s": "long"}})


def test_plant_file_maps_ports_and_resolves_the_fmu_next_to_it(tmp_path):
    (tmp_path / "sub").mkdir()
    plant_file = tmp_path / "sub" / "ferry.toml"
    plant_file.write_text('name = "ferry"\n[vessel]\nfmu = "build/Ferry.fmu"\ninputs = "tau_body"\n'
                          'outputs = "eta"\nstart_tolerance_m = 0.2\n[vessel.ports]\nX = "surge"\n'
                          'psi = { variable = "hdg", factor = 0.0174533 }\n')
    plant = Plant.from_toml(plant_file)
    assert plant.label == "ferry"
    assert Path(plant.fmu) == tmp_path / "sub" / "build" / "Ferry.fmu"
    sc = resolve(OPEN, plant=plant_file)
    assert sc.vessel.fmu == str((tmp_path / "sub" / "build" / "Ferry.fmu").resolve())
    assert (sc.vessel.inputs, sc.vessel.outputs, sc.vessel.start_tolerance_m) == ("tau_body", "eta", 0.2)
    assert sc.vessel.ports["X"].variable == "surge" and sc.vessel.ports["psi"].factor == 0.0174533
    assert sc.vessel.model == "milliampere" and not sc.plant_in_process


def test_bad_plant_files_name_the_file_and_the_fix(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read the plant file"):
        Plant.from_toml(tmp_path / "missing.toml")
    (tmp_path / "nofmu.toml").write_text('[vessel]\ninputs = "tau_body"\n')
    with pytest.raises(ScenarioError, match=r"nofmu\.toml: \[vessel\] fmu: missing"):
        Plant.from_toml(tmp_path / "nofmu.toml")
    (tmp_path / "model.toml").write_text('[vessel]\nfmu = "a.fmu"\nmodel = "northern_clipper"\n')
    with pytest.raises(ScenarioError, match="does not choose the vessel model"):
        Plant.from_toml(tmp_path / "model.toml")
    (tmp_path / "bad.toml").write_text('[vessel\n')
    with pytest.raises(ScenarioError, match="not valid TOML"):
        Plant.from_toml(tmp_path / "bad.toml")


def test_unusable_run_directory_is_bad_input_not_a_traceback(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("")
    with pytest.raises(RunSetupError, match="run directory"):
        run(OPEN, out_dir=blocker / "run")
    with pytest.raises(RunSetupError, match="run id"):
        run(OPEN, run_id="no/slashes", out_dir=tmp_path / "r")


def test_shipped_scenarios_by_kind():
    docking, holding = shipped_scenarios("docking"), shipped_scenarios("station_keeping")
    assert OPEN in docking and ROOT / "scenarios" / "milliampere_station_keeping.toml" in holding
    assert not set(docking) & set(holding)
    assert sorted(docking + holding) == shipped_scenarios()
    with pytest.raises(ValueError):
        shipped_scenarios("racing")


def test_cases_cross_plants_and_scenarios_with_readable_ids(tmp_path):
    params = cases([None, "scenario", tmp_path / "Ferry.fmu"], [OPEN, OBSTACLES])
    assert [p.id for p in params] == [
        "default-milliampere_open_harbor", "default-milliampere_obstacles_closed_loop",
        "scenario-milliampere_open_harbor", "scenario-milliampere_obstacles_closed_loop",
        "Ferry-milliampere_open_harbor", "Ferry-milliampere_obstacles_closed_loop"]
    assert isinstance(params[-1].values[0], Plant)


# -- results and assertions on a crafted run folder -----------------------------------------------------------
def _run_folder(tmp_path: Path, scenario: Path, eta: np.ndarray, summary: dict, h: float = 0.1) -> RunResult:
    """A run folder as the orchestrator writes it: scenario.json, trajectory.csv, summary.json."""
    sc = load_scenario(scenario)
    d = tmp_path / "run"
    d.mkdir()
    (d / "scenario.json").write_text(json.dumps({"source": sc.source, "scenario": scenario_to_dict(sc),
                                                 "options": {}}))
    with open(d / "trajectory.csv", "w") as fh:
        fh.write("t,x,y,psi,u,v,r,fx1,fy1,fx2,fy2\n")
        for k, (x, y, psi) in enumerate(eta.tolist()):
            u = "" if k == len(eta) - 1 else "1.0,0.0,1.0,0.0"
            fh.write(f"{k * h!r},{x!r},{y!r},{psi!r},0.5,0.0,0.0,{u or ',,,'}\n")
    (d / "summary.json").write_text(json.dumps(summary))
    sc2, _ = read_resolved(d / "scenario.json")
    return RunResult(exit_code=1, run_id="crafted", run_dir=d, scenario=sc2, summary=summary)


def _straight(x0: float, x1: float, y: float, n: int = 50) -> np.ndarray:
    return np.column_stack([np.linspace(x0, x1, n), np.full(n, y), np.full(n, math.pi)])


def test_trajectory_reads_as_arrays_with_the_last_command_empty(tmp_path):
    r = _run_folder(tmp_path, OPEN, _straight(80, 70, 45, 11), {"exit_reason": "time_limit"})
    tr = r.trajectory
    assert isinstance(tr, Trajectory) and len(tr) == 11 and tr.eta.shape == (11, 3)
    assert tr.command_names == ("fx1", "fy1", "fx2", "fy2")
    assert tr.u.shape == (11, 4) and np.isnan(tr.u[-1]).all() and (tr.u[0] == [1, 0, 1, 0]).all()
    assert tr.t[-1] == pytest.approx(1.0)


def test_collision_is_named_with_the_obstacle_time_and_place(tmp_path):
    # along y = 30 the hull (5 x 2.8 m) runs into obstacle 'middle' (x 37..47, y 25..35) from the north
    r = _run_folder(tmp_path, OBSTACLES, _straight(70, 40, 30, 301), {
        "exit_reason": "collision", "sim_time_s": 30.0, "events": [
            {"step": 100, "t": 10.0, "kind": "replan", "source": "planner", "message": "new route"},
            {"step": 250, "t": 25.0, "kind": "collision", "source": "orchestrator", "message": "the hull touched"}]})
    with pytest.raises(AssertionError) as err:
        assert_no_collision(r)
    msg = str(err.value)
    assert msg.startswith("hull crossed into obstacle 'middle' at t = ")
    t_hit = float(msg.split("at t = ")[1].split(" s")[0])
    assert 19.0 < t_hit < 21.5                  # bow (x - 2.5 m) reaches x = 47 at t = (70 - 49.5) / 1
    assert "vessel at x 4" in msg and "heading 180 deg" in msg
    assert "worst" in msg and "last event replan at 10 s (new route)" in msg
    assert f"run folder: {r.run_dir}" in msg
    assert clearance(r).against == "obstacle[1]" and clearance(r).distance_m < -1.0


def test_a_close_pass_fails_a_margin_but_not_the_plain_check(tmp_path):
    # y = 22: the hull's east side at y = 23.4 passes 1.6 m west of 'middle' (y >= 25), 3.6 m from 'west'
    r = _run_folder(tmp_path, OBSTACLES, _straight(70, 30, 22.0, 201), {"exit_reason": "time_limit"})
    c = assert_no_collision(r)
    assert c.distance_m == pytest.approx(1.6, abs=0.01) and c.against == "obstacle[1]"
    with pytest.raises(AssertionError, match=r"^hull came within 1\.\d\d m of obstacle 'middle' at t = .* "
                                             r"\(required clearance 2 m\), vessel at .*; closest 1\.60 m at t = "):
        assert_no_collision(r, margin_m=2.0)


def test_not_docked_says_how_far_when_and_the_last_event(tmp_path):
    r = _run_folder(tmp_path, OPEN, _straight(80, 60, 45, 21), {
        "exit_reason": "time_limit", "docked": False, "sim_time_s": 250.0, "final_position_error_m": 3.44,
        "final_heading_error_deg": 12.2, "planner": {"solves": 25, "failures": 2}, "events": [
            {"step": 1200, "t": 120.0, "kind": "solve_failed", "source": "planner", "message": "Infeasible"},
            {"step": 2500, "t": 250.0, "kind": "solve_failed", "source": "planner", "message": "Maximum_Iterations"},
            {"step": 2500, "t": 250.0, "kind": "time_limit", "source": "orchestrator"}]})
    with pytest.raises(AssertionError, match=r"^not docked: 3\.4 m and 12 deg from the dock at the time limit "
                                             r"\(250 s\); last event solve_failed at 250 s \(Maximum_Iterations\)"):
        assert_docked(r)
    with pytest.raises(AssertionError, match=r"^2 of 25 planner solves failed \(allowed 0\); first at t = 120 s: "
                                             r"Infeasible"):
        assert_solves(r)
    assert_solves(r, max_failures=2)


def test_docked_within_tighter_tolerances(tmp_path):
    r = _run_folder(tmp_path, OPEN, _straight(80, 60, 45, 21), {
        "exit_reason": "docked", "docked": True, "reached": True, "final_position_error_m": 0.44,
        "final_heading_error_deg": 2.4})
    assert_docked(r)
    assert_docked(r, position_m=0.5, heading_deg=3.0)
    with pytest.raises(AssertionError, match=r"docked, but 0\.44 m from the dock at the end \(allowed 0\.3 m\)"):
        assert_docked(r, position_m=0.3)
    with pytest.raises(AssertionError, match=r"^not reached the target"):
        assert_reached(_run_folder(tmp_path / "b", OPEN, _straight(80, 60, 45, 5), {"exit_reason": "time_limit"})
                       if (tmp_path / "b").mkdir() is None else None)


def test_a_run_without_summary_says_so(tmp_path):
    d = tmp_path / "empty"
    d.mkdir()
    r = RunResult(exit_code=3, run_id="x", run_dir=d, scenario=load_scenario(OPEN), summary={})
    assert r.exit_reason == "no_summary" and "wrote no summary.json" in r.failure
    assert r.recording is None and r.events == ()
    with pytest.raises(AssertionError, match="not docked: never reached the dock in a run that wrote no summary"):
        assert_docked(r)
