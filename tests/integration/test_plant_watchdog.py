"""An FMU that crashes (a real segmentation fault) or hangs in doStep ends the run with plant_lost, summary,
trajectory and recording written, exit 3, within run.step_timeout_s + 2 s: in its own process (the plant
participant's watchdog) and in the orchestrator's process (the plant guard and the launcher's post-mortem).
The same plant when it behaves gives the in-process trajectory bit for bit out of process."""
from __future__ import annotations

import re
import subprocess
import sys
import textwrap
from datetime import datetime

import pytest

from _berth import ROOT, berth, read_recording, summary, write_scenario

pytestmark = pytest.mark.integration

HOLD = ROOT / "scenarios" / "milliampere_station_keeping.toml"
TIMEOUT_S = 3.0

_SLAVE = '''
import ctypes
import time

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class {name}(Fmi2Slave):
    """A plant that holds its initial pose, then {what} at t >= 1 s."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.x = self.y = self.psi = self.u = self.v = self.r = 0.0
        self.x0, self.y0, self.psi0 = 40.0, 22.0, 0.52
        self.fx1 = self.fy1 = self.fx2 = self.fy2 = 0.0
        for n in ("fx1", "fy1", "fx2", "fy2"):
            self.register_variable(Real(n, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous))
        for n in ("x", "y", "psi", "u", "v", "r"):
            self.register_variable(Real(n, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                                        initial=Fmi2Initial.exact))
        for n in ("x0", "y0", "psi0"):
            self.register_variable(Real(n, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))

    def exit_initialization_mode(self):
        self.x, self.y, self.psi = self.x0, self.y0, self.psi0

    def do_step(self, t, h):
        if t >= 1.0:
            {action}
        return True
'''
ACTIONS = {"Crashing": ("crashes (SIGSEGV)", "ctypes.string_at(0)"),
           "Hanging": ("hangs", "time.sleep(3600)")}


@pytest.fixture(scope="module")
def bad_fmus(tmp_path_factory):
    out = {}
    for name, (what, action) in ACTIONS.items():
        d = tmp_path_factory.mktemp(name)
        (d / f"{name.lower()}.py").write_text(textwrap.dedent(_SLAVE.format(name=name, what=what, action=action)))
        subprocess.run([sys.executable, "-m", "pythonfmu", "build", "-f", f"{name.lower()}.py", "-d", str(d)],
                       cwd=d, check=True, capture_output=True)
        out[name] = d / f"{name}.fmu"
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
