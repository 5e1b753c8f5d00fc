"""End-to-end runs: the orchestrator, the FMU plant and the controller as real processes over Zenoh."""
from __future__ import annotations

import math
import os
import signal
import time

import numpy as np
import pytest

from berth.testing import assert_no_collision, assert_reached
from plant.errors import PlantConfigError
from _berth import (ROOT, berth, berth_popen, explain, read_recording, run_once, scalar_series, summary, trajectory,
                    wait_for_text, write_scenario)

pytestmark = [pytest.mark.integration, pytest.mark.serial]

MILLI = ROOT / "scenarios" / "milliampere_station_keeping.toml"
CLIPPER = ROOT / "scenarios" / "clipper_station_keeping.toml"



@pytest.fixture(scope="module")
def milli_run(fmu_dir, tmp_path_factory):
    return run_once(tmp_path_factory.mktemp("milli"), MILLI, fmu_dir=fmu_dir, run_id="milli-sk")


@pytest.mark.slow
def test_milliampere_station_keeping_reaches_and_holds(milli_run):
    r = milli_run
    assert r.exit_code == 0, explain(r)
    assert_no_collision(r)
    assert_reached(r, position_m=0.5, heading_deg=5.0)
    s = r.summary
    assert s["reached"] is True and s["exit_reason"] == "reached"
    assert s["final_position_error_m"] < 0.5
    assert s["final_heading_error_deg"] < 5.0
    assert s["collided"] is False and s["min_clearance_m"] > 0
    assert s["pace"] == "lockstep" and s["method"] is None and s["vessel"] == "milliampere"
    assert s["steps"] == round(s["sim_time_s"] / 0.1)
    assert s["time_to_target_s"] <= s["sim_time_s"] - 5.0 + 1e-9
    roles = {p["role"]: p for p in s["participants"]}
    assert set(roles) == {"orchestrator", "controller"}
    assert roles["controller"]["pid"] != roles["orchestrator"]["pid"]
    assert roles["controller"]["host"]
    for f in ("recording.rrd", "summary.json", "trajectory.csv", "run.log", "controller.log"):
        assert (r.run_dir / f).is_file(), f
    assert s["recording"]["unreadable_segments"] == []


@pytest.mark.slow
def test_recording_holds_every_process_and_matches_the_trajectory(milli_run):
    r = milli_run
    assert r.recording is not None, explain(r)
    rec = read_recording(r.recording)
    for entity in ("/world/harbor", "/world/dock", "/world/vessel/hull", "/plots/eta/x", "/plots/nu/u",
                   "/controller/tau/X", "/controller/commands/fx1", "/controller/tracking_error/x", "/events"):
        assert entity in rec, f"{entity} missing; have {sorted(rec)}"
    traj = r.trajectory
    t, x = scalar_series(rec, "/plots/eta/x")
    assert len(t) == len(traj)
    assert x[-1] == pytest.approx(traj.eta[-1, 0], abs=1e-9)
    assert t[-1] == pytest.approx(traj.t[-1], abs=1e-6)
    hull_rows = sum(b.num_rows for b in rec["/world/vessel/hull"])
    assert hull_rows == len(traj)
    # the controller's commands are the ones the plant received
    tc, fx1 = scalar_series(rec, "/controller/commands/fx1")
    applied = traj.u[:-1, traj.command_names.index("fx1")]
    assert len(fx1) == len(applied)
    np.testing.assert_array_equal(fx1, applied)


@pytest.mark.slow
def test_clipper_station_keeping_reaches_and_holds(berth_run):
    r = berth_run(CLIPPER)
    assert r.exit_code == 0, explain(r)
    assert_no_collision(r)
    assert_reached(r, position_m=0.5, heading_deg=5.0)
    s = r.summary
    assert s["reached"] is True
    assert s["final_position_error_m"] < 0.5 and s["final_heading_error_deg"] < 5.0
    assert s["collided"] is False


def test_lockstep_runs_are_identical(berth_run):
    runs = [berth_run(MILLI, max_time_s=15) for _ in range(2)]
    for r in runs:
        assert r.exit_code == 1, explain(r)
    a, b = ((r.run_dir / "trajectory.csv").read_bytes() for r in runs)
    assert len(a.splitlines()) == 1 + 151  # header + samples 0..150
    assert a == b


def test_fmu_with_other_variable_names_swaps_in_by_port_mapping(berth_run, built_fmus, tmp_path):
    alt = built_fmus["MilliAmpereAlt"]
    ports = """
[vessel.ports]
x = "north"
y = "east"
psi = "heading"
u = "surge"
v = "sway"
r = "yaw_rate"
fx1 = "thrust_fwd_x"
fy1 = "thrust_fwd_y"
fx2 = "thrust_aft_x"
fy2 = "thrust_aft_y"
x0 = "north0"
y0 = "east0"
psi0 = "heading0"
u0 = "surge0"
v0 = "sway0"
r0 = "yaw_rate0"
"""
    from fmpy import read_model_description

    names = {v.name for v in read_model_description(str(alt)).modelVariables}
    assert "x" not in names and "north" in names, "the Alt FMU must really use other names"
    scen = write_scenario(tmp_path / "alt.toml", MILLI, {'model = "milliampere"': f'model = "milliampere"\nfmu = "{alt}"'},
                          append=ports)
    ref, swapped = berth_run(MILLI, max_time_s=10), berth_run(scen, max_time_s=10)
    for r in (ref, swapped):
        assert r.exit_code == 1, explain(r)
    assert swapped.summary["fmu"] == str(alt)
    assert (ref.run_dir / "trajectory.csv").read_bytes() == (swapped.run_dir / "trajectory.csv").read_bytes()


def test_unmapped_fmu_variable_is_a_clear_error(berth_run, built_fmus, tmp_path):
    alt = built_fmus["MilliAmpereAlt"]
    scen = write_scenario(tmp_path / "alt.toml", MILLI, {'model = "milliampere"': f'model = "milliampere"\nfmu = "{alt}"'})
    with pytest.raises(PlantConfigError) as err:
        berth_run(scen)
    msg = str(err.value)
    assert "role 'fx1'" in msg and "[vessel.ports]" in msg and "thrust_fwd_x" in msg


def test_bad_scenario_exits_2_naming_file_and_key(fmu_dir, tmp_path):
    scen = write_scenario(tmp_path / "bad.toml", MILLI, {"[start]": "[start]\nspeed = 3"})
    res = berth("run", scen, "--out", tmp_path / "out", fmu_dir=fmu_dir)
    assert res.returncode == 2
    assert str(scen) in res.stdout and "start.speed" in res.stdout


def test_missing_fmu_exits_2(fmu_dir, tmp_path):
    res = berth("run", MILLI, "--out", tmp_path / "out", "--fmu", tmp_path / "none.fmu", fmu_dir=fmu_dir)
    assert res.returncode == 2
    assert "berth build-fmus" in res.stdout
    assert summary(tmp_path / "out")["exit_reason"] == "bad_fmu"


def _long_scenario(tmp_path):
    # never reached: the hold time exceeds the run, so only a failure can end it early
    return write_scenario(tmp_path / "long.toml", MILLI, {"hold_s = 5.0": "hold_s = 100000.0",
                                                          "max_time_s = 300": "max_time_s = 100000"})


def _controller_pid(out):
    text = wait_for_text(out / "run.log", "spawned controller (pid ")
    return int(text.split("spawned controller (pid ", 1)[1].split(")", 1)[0])


def test_killed_controller_is_detected_and_the_run_is_written(fmu_dir, tmp_path):
    out = tmp_path / "run"
    proc = berth_popen("run", _long_scenario(tmp_path), "--out", out, fmu_dir=fmu_dir, log=tmp_path / "o.log")
    try:
        pid = _controller_pid(out)
        wait_for_text(out / "run.log", "run_started")
        time.sleep(1.0)
        os.kill(pid, signal.SIGKILL)
        rc = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert rc == 3
    s = summary(out)
    assert s["exit_reason"] == "participant_lost"
    assert "controller" in s["failure"] and "signal 9" in s["failure"]
    lost = [e for e in s["events"] if e["kind"] == "participant_lost"]
    assert lost and lost[0]["data"]["role"] == "controller"
    assert s["steps"] > 0
    rec = read_recording(out / "recording.rrd")
    assert "/world/vessel/hull" in rec
    assert len(trajectory(out)) == s["steps"] + 1


def test_frozen_controller_is_detected(fmu_dir, tmp_path):
    out = tmp_path / "run"
    proc = berth_popen("run", _long_scenario(tmp_path), "--out", out, fmu_dir=fmu_dir, log=tmp_path / "o.log")
    pid = None
    try:
        pid = _controller_pid(out)
        wait_for_text(out / "run.log", "run_started")
        time.sleep(0.5)
        os.kill(pid, signal.SIGSTOP)
        rc = proc.wait(timeout=90)
    finally:
        if pid:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert rc == 3
    s = summary(out)
    assert s["exit_reason"] in ("participant_lost", "participant_stalled")
    assert "controller" in s["failure"]


def test_participant_started_by_hand_joins_with_no_spawn(fmu_dir, tmp_path):
    from messages.bus import free_tcp_endpoint

    endpoint = free_tcp_endpoint()
    out = tmp_path / "run"
    orch = berth_popen("run", MILLI, "--out", out, "--run-id", "by-hand", "--no-spawn", "--listen", endpoint,
                       "--max-time", "120", fmu_dir=fmu_dir, log=tmp_path / "o.log")
    # berth run writes the run's secret for hand-started participants and prints how to start them
    wait_for_text(tmp_path / "o.log", f"--secret-file {(out / 'secret').resolve()}")
    ctrl = berth_popen("controller", "--run", "by-hand", "--connect", endpoint, "--secret-file", out / "secret",
                       fmu_dir=fmu_dir, log=tmp_path / "c.log")
    try:
        rc = orch.wait(timeout=300)
        crc = ctrl.wait(timeout=30)
    finally:
        for p in (orch, ctrl):
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
    assert rc == 0, (tmp_path / "o.log").read_text()
    assert crc == 0
    s = summary(out)
    assert s["reached"] and {p["role"] for p in s["participants"]} == {"orchestrator", "controller"}
    assert "/controller/tau/X" in read_recording(out / "recording.rrd")


def test_missing_participant_is_named_after_the_startup_timeout(fmu_dir, tmp_path):
    scen = write_scenario(tmp_path / "s.toml", MILLI, {"max_time_s = 300": "max_time_s = 300\nstartup_timeout_s = 2"})
    res = berth("run", scen, "--out", tmp_path / "out", "--no-spawn", fmu_dir=fmu_dir)
    assert res.returncode == 3
    s = summary(tmp_path / "out")
    assert s["exit_reason"] == "startup_failed"
    assert "controller" in s["failure"] and "did not join" in s["failure"]


def test_realtime_pace(berth_run):
    r = berth_run(MILLI, pace="realtime", realtime_factor=25, max_time_s=10)
    assert r.exit_code == 1, explain(r)
    s = r.summary
    assert s["pace"] == "realtime:25"
    assert s["steps"] == 100
    # paced: never faster than asked (it can only be slower on a loaded machine)
    assert s["real_time_factor"] <= 25 * 1.05
    assert math.isclose(s["sim_time_s"], 10.0)


def test_relative_run_directory_works_like_make_demo(fmu_dir, tmp_path):
    # make demo passes --out runs/demo: relative paths must reach fmpy as absolute ones
    berth("run", MILLI, "--out", "runs/rel", "--max-time", "2", fmu_dir=fmu_dir, check_rc=1, cwd=tmp_path)
    s = summary(tmp_path / "runs" / "rel")
    assert s["steps"] == 20 and s["exit_reason"] == "time_limit"
    assert (tmp_path / "runs" / "rel" / "recording.rrd").is_file()


@pytest.mark.slow
def test_sigterm_ends_the_run_as_interrupted_with_everything_written(fmu_dir, tmp_path):
    """`kill`, `timeout` or a cancelled CI job: the launcher turns SIGTERM into one interrupt of the run."""
    out = tmp_path / "run"
    proc = berth_popen("run", _long_scenario(tmp_path), "--out", out, fmu_dir=fmu_dir, log=tmp_path / "o.log")
    try:
        wait_for_text(out / "run.log", "run_started")
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert rc == 3
    s = summary(out)
    assert s["exit_reason"] == "interrupted" and s["steps"] > 0
    assert len(trajectory(out)) == s["steps"] + 1
    assert "/world/vessel/hull" in read_recording(out / "recording.rrd")
