"""An FMU that crashes (a real segmentation fault) or hangs in doStep ends the run with plant_lost, summary,
trajectory and recording written, exit 3, within run.step_timeout_s + 2 s: in its own process (the plant
participant's watchdog) and in the orchestrator's process (the plant guard and the launcher's post-mortem).
The same plant when it behaves gives the in-process trajectory bit for bit out of process."""
from __future__ import annotations

import re
from datetime import datetime

import pytest

from _berth import ROOT, berth, read_recording, summary, write_scenario
from plants.holding import build_holding_plant

pytestmark = [pytest.mark.integration, pytest.mark.serial]

HOLD = ROOT / "scenarios" / "milliampere_station_keeping.toml"
TIMEOUT_S = 3.0

ACTIONS = {"Crashing": ("crashes (SIGSEGV)", "ctypes.string_at(0)"),
           "Hanging": ("hangs", "time.sleep(3600)")}


@pytest.fixture(scope="module")
def bad_fmus(tmp_path_factory):
    out = {}
    for name, (what, action) in ACTIONS.items():
        out[name] = build_holding_plant(tmp_path_factory.mktemp(name), name, what, action)
    return out


def _log_time(log: str, pattern: str) -> datetime:
    m = re.search(r"^(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) .*" + pattern, log, re.M)
    assert m, f"{pattern!r} not in run.log"
    return datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f")


EXPECTED = {("Hanging", "process"): "did not answer", ("Crashing", "process"): "signal 11",
            ("Hanging", "in_process"): "did not return", ("Crashing", "in_process"): "SIGSEGV"}


@pytest.mark.slow
@pytest.mark.parametrize("where", ["process", "in_process"])
@pytest.mark.parametrize("name", list(ACTIONS))
def test_crashing_or_hanging_plant_ends_the_run_cleanly(name, where, bad_fmus, fmu_dir, tmp_path):
    sc = write_scenario(tmp_path / "bad.toml", HOLD, {"[vessel]\n": f'[vessel]\nfmu = "{bad_fmus[name]}"\n',
                                                      "[run]\n": f"[run]\nstep_timeout_s = {TIMEOUT_S}\n"})
    out = tmp_path / "run"
    res = berth("run", sc, "--out", out, "--run-id", f"wd-{name.lower()}", "--plant", where, fmu_dir=fmu_dir)
    assert res.returncode == 3, res.stdout + res.stderr
    s = summary(out)
    assert s["exit_reason"] == "plant_lost"
    lost = [e for e in s["events"] if e["kind"] == "plant_lost"]
    assert lost and EXPECTED[name, where] in lost[0]["message"], lost
    assert lost[0]["t"] == pytest.approx(1.0, abs=0.11)
    assert [e["kind"] for e in s["events"]][0] == "run_started"
    assert any(e["kind"] == "run_end" for e in s["events"])
    logs = ("plant.log", "controller.log") if where == "process" else ("controller.log",)
    for f in ("recording.rrd", "trajectory.csv", *logs):
        assert (out / f).is_file(), f
    assert "/world/vessel/hull" in read_recording(out / "recording.rrd")
    assert len((out / "trajectory.csv").read_text().splitlines()) >= 10
    log = (out / "run.log").read_text()
    started, ended = _log_time(log, "event run_started"), _log_time(log, r"run \S+ ended")
    # the hang or crash comes 1 s of sim time after the start (~20 ms of wall time)
    assert (ended - started).total_seconds() <= TIMEOUT_S + 2.0 + 0.5


@pytest.mark.slow
def test_out_of_process_plant_gives_the_in_process_trajectory(fmu_dir, tmp_path):
    runs = {}
    for where in ("in_process", "process"):
        out = tmp_path / where
        berth("run", HOLD, "--out", out, "--run-id", f"where-{where.replace('_', '-')}", "--plant", where,
              fmu_dir=fmu_dir, check_rc=0)
        runs[where] = (out / "trajectory.csv").read_bytes()
        roles = [p["role"] for p in summary(out)["participants"]]
        assert ("plant" in roles) == (where == "process")
    assert runs["in_process"] == runs["process"]
