"""Input limits end to end (issue 12, part 5), with real processes, real FMUs and a real second Zenoh peer:

- a rogue peer on the run's endpoint answers every state with incomplete, unknown-role and wrong-step commands,
  replays the controller's own commands, and sends 200,000-deep JSON and a 2 MiB payload on the run's keys:
  the run is not aborted, its trajectory is byte-identical to a clean run's, and the attempts are in the logs.
  On an authenticated bus (``messages.auth``) a stranger cannot even join, so the rogue is an insider: a second
  session with the run's secret, logged in as the controller (a buggy or compromised controller), whose
  messages pass authentication and meet these checks;
- scenario files over the size and count limits exit 2 at once, naming the file, the key and the limit;
- broken FMUs (garbage or truncated shared library, Python code that fails to import, a crash while loading)
  exit 2, ``bad_fmu``, with the FMU file, what failed and the FMU's own messages, in process and out of process.
"""
from __future__ import annotations

import json
import math
import queue
import re
import threading
import time
import zipfile

import pytest

from plants.holding import build_holding_plant

from messages.errors import ScenarioError
from plant.errors import PlantConfigError
from _berth import ROOT, berth, explain, run_once, summary, wait_for_text, write_scenario

pytestmark = [pytest.mark.integration, pytest.mark.serial]

HOLD = ROOT / "scenarios" / "milliampere_station_keeping.toml"
ROGUE_RUN_S = 20.0
DEEP = b"[" * 200_000 + b"]" * 200_000


# -- a rogue peer --------------------------------------------------------------------------------------------

class Rogue(threading.Thread):
    """A second Zenoh session on a run's endpoint that misbehaves on every state it sees (never with a complete
    command for the awaited step: that would be steering, which is authentication's to stop)."""

    WRONG_STEP_EVERY = 5
    """A wrong-step command every this many states: fewer than the replays, so counting a replay as a wrong
    step would show in the orchestrator's count."""

    def __init__(self, endpoint: str, run_id: str, console, secret_file=None):
        super().__init__(name="rogue", daemon=True)
        self.endpoint, self.run_id, self.console, self.secret_file = endpoint, run_id, console, secret_file
        self.stop = threading.Event()
        self.states = 0
        self.sent = {"incomplete": 0, "unknown_roles": 0, "wrong_step": 0, "replay": 0, "deep": 0, "oversize": 0}
        self.error: BaseException | None = None

    def run(self) -> None:
        try:
            self._run()
        except BaseException as exc:  # reported by the test
            self.error = exc

    def _run(self) -> None:
        from messages.bus import Bus, ZenohOptions
        from messages.codec import encode
        from messages.types import ThrusterCommand, VesselState

        wait_for_text(self.console, "endpoint", timeout=120)  # the orchestrator listens
        if self.secret_file is None:
            bus = Bus.open(ZenohOptions(connect=(self.endpoint,)), self.run_id)
        else:
            from messages.auth import RunSecret

            bus = Bus.open(ZenohOptions(connect=(self.endpoint,)), self.run_id, role="controller",
                           secret=RunSecret.from_file(self.secret_file))
        try:
            keys = bus.keys
            states = bus.subscribe_queue(keys.state, VesselState)
            commands = bus.subscribe_queue(keys.command, ThrusterCommand)
            replayed: set[int] = set()
            full = {"fx1": 123.0, "fy1": -45.0, "fx2": 123.0, "fy2": 45.0}
            while not self.stop.is_set():
                try:
                    st = states.get(timeout=0.05)
                except queue.Empty:
                    continue
                k, self.states = st.step, self.states + 1
                send = lambda kind, cmd: (bus.publish(keys.command, cmd), self._count(kind))  # noqa: E731
                send("incomplete", ThrusterCommand(step=k, t=st.t, values={"fx1": 500.0, "fy1": 0.0}, source="rogue"))
                send("unknown_roles", ThrusterCommand(step=k, t=st.t, values={**full, "fx9": 1.0}, source="rogue"))
                if self.states % self.WRONG_STEP_EVERY == 0:
                    wrong = k - 3 if k >= 3 else k + 10**6  # a step already applied, or one that never comes
                    send("wrong_step", ThrusterCommand(step=wrong, t=st.t, values=full, source="rogue"))
                if self.states % 50 == 1:
                    for key in (keys.command, keys.state, keys.plan, keys.event):
                        bus.put_bytes(key, DEEP)
                        self._count("deep")
                    bus.put_bytes(keys.command, b" " * (2 << 20) + encode(st))
                    self._count("oversize")
                while True:  # the real controller's commands, once more each (as a re-sent state gets them)
                    try:
                        cmd = commands.get_nowait()
                    except queue.Empty:
                        break
                    if cmd.source != "rogue" and cmd.step not in replayed:
                        replayed.add(cmd.step)
                        send("replay", cmd)
        finally:
            bus.close()

    def _count(self, kind: str) -> None:
        self.sent[kind] += 1


def _clean_and_rogue_runs(fmu_dir, base):
    from messages.bus import ZenohOptions, free_tcp_endpoint

    clean = run_once(base / "clean", HOLD, fmu_dir=fmu_dir, run_id="limits-clean", max_time_s=ROGUE_RUN_S)
    endpoint, run_id = free_tcp_endpoint(), "limits-rogue"
    (base / "rogue").mkdir()
    from messages.auth import RunSecret

    # the rogue holds the run's secret (see the module docstring): it gets past the login and the signatures
    secret_file = RunSecret.generate().write(base / "secret")
    changes = {"zenoh": ZenohOptions(secret_file=str(secret_file))}
    rogue = Rogue(endpoint, run_id, base / "rogue" / "console.log", secret_file)
    rogue.start()
    try:
        attacked = run_once(base / "rogue", HOLD, fmu_dir=fmu_dir, run_id=run_id, listen=endpoint,
                            max_time_s=ROGUE_RUN_S, **changes)
    finally:
        rogue.stop.set()
        rogue.join(timeout=10)
    return clean, attacked, rogue


@pytest.fixture(scope="module")
def rogue_runs(fmu_dir, tmp_path_factory):
    return _clean_and_rogue_runs(fmu_dir, tmp_path_factory.mktemp("rogue"))


def _logs(result) -> dict[str, str]:
    d = result.run_dir
    return {p.name: p.read_text(errors="replace") for p in [*d.glob("*.log"), d.parent / "console.log"] if p.is_file()}


@pytest.mark.slow
def test_a_rogue_peer_neither_aborts_nor_changes_a_lockstep_run(rogue_runs):
    clean, attacked, rogue = rogue_runs
    assert rogue.error is None, repr(rogue.error)
    assert clean.exit_reason == "time_limit", explain(clean)
    assert (attacked.exit_code, attacked.exit_reason) == (clean.exit_code, clean.exit_reason), explain(attacked)
    assert attacked.failure is None
    assert (attacked.run_dir / "trajectory.csv").read_bytes() == (clean.run_dir / "trajectory.csv").read_bytes()
    assert len(attacked.trajectory) == round(ROGUE_RUN_S / 0.1) + 1
    for name, text in _logs(attacked).items():
        assert "Traceback" not in text and "RecursionError" not in text, f"{name}:\n{text[-3000:]}"
    # the clean run had nothing to ignore: the controller's own answers are never "bad"
    assert not clean.events_of("bad_message")
    assert "ignored a command" not in (clean.run_dir / "run.log").read_text()


@pytest.mark.slow
def test_the_rogue_peers_attempts_are_logged_rate_limited_and_counted(rogue_runs):
    _, attacked, rogue = rogue_runs
    if rogue.states == 0:  # with an authenticated bus the rogue cannot join: nothing reached the run to log
        pytest.skip("the rogue peer never received a state (it could not join the run)")
    rid = attacked.run_id
    log = (attacked.run_dir / "run.log").read_text()
    controller = (attacked.run_dir / "controller.log").read_text()
    # the codec, in every receiver: one line naming the key and the reason, no traceback
    assert f"rejected message: berth/{rid}/command: nested deeper than 64" in log
    assert f"rejected message: berth/{rid}/event: nested deeper than 64" in log
    assert re.search(rf"rejected message: berth/{rid}/command: payload of \d+ bytes is over the limit of 1048576 "
                     r"bytes for 'command' messages", log)
    assert f"rejected message: berth/{rid}/event: nested deeper than 64" in controller
    # (a deep `state` from its "controller" login never reaches the controller: the router lets only the
    # orchestrator put states)
    # the orchestrator: the first few of each reason in full, then counts, and the totals at the end
    for reason in ("incomplete", "unknown_roles", "wrong_step"):
        assert 1 <= log.count(f"ignored a command ({reason}):") <= 3, reason
    assert "lacks fx2, fy2" in log and "has unknown role(s) fx9" in log
    m = re.search(r"ignored commands during the run: (.*)", log)
    assert m, log[-3000:]
    counted = {reason: int(n) for n, reason in (item.split() for item in m.group(1).split(", "))}
    assert set(counted) == {"incomplete", "unknown_roles", "wrong_step"}
    for reason, n in counted.items():
        assert 1 <= n <= rogue.sent[reason], (reason, n, rogue.sent)
    assert counted["incomplete"] > 3, counted  # more than were logged in full
    assert rogue.sent["replay"] > rogue.sent["wrong_step"]  # so a replay counted as wrong would show:
    assert counted["wrong_step"] <= rogue.sent["wrong_step"], (counted, rogue.sent)
    events = attacked.events_of("bad_message")
    assert sorted(e.data["reason"] for e in events) == ["incomplete", "unknown_roles", "wrong_step"]
    assert {e.data["reason"]: e.data["count"] for e in events} == counted
    assert all(e.source == "orchestrator" and e.data["key"] == f"berth/{rid}/command" for e in events)


# -- scenario limits -----------------------------------------------------------------------------------------

def _with_harbor(path, n):
    pts = ", ".join(f"[{60 + 1000 * math.cos(2 * math.pi * i / n):.3f}, {35 + 1000 * math.sin(2 * math.pi * i / n):.3f}]"
                    for i in range(n))
    return write_scenario(path, HOLD, {"polygon = [[0, 0], [100, 0], [100, 60], [0, 60]]": f"polygon = [{pts}]"})


@pytest.mark.slow
def test_a_million_vertex_harbor_exits_2_at_once_naming_the_limit(fmu_dir, tmp_path):
    toml = _with_harbor(tmp_path / "huge.toml", 10**6)
    t0 = time.monotonic()
    res = berth("run", toml, "--out", tmp_path / "run1", fmu_dir=fmu_dir, timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    assert time.monotonic() - t0 < 30  # it took 100 s and 805 MB to validate, then failed as "did not join"
    size = toml.stat().st_size
    assert f"berth run: {toml}: the scenario file is {size:,} bytes; the limit is 1,048,576 bytes" in res.stdout
    assert "Traceback" not in res.stdout + res.stderr
    assert not (tmp_path / "run1").exists()  # refused before anything was written or started
    # the same harbor in a run folder's scenario.json (not a TOML file, no size limit there): the count limit
    resolved = tmp_path / "scenario.json"
    from messages.scenario import load_scenario, scenario_to_dict

    d = scenario_to_dict(load_scenario(HOLD))
    d["harbor"] = {"polygon": [[60.0 + i * 1e-3, 35.0] for i in range(10**6)]}
    resolved.write_text(json.dumps({"source": str(HOLD), "scenario": d, "options": {}}))
    res = berth("run", resolved, "--out", tmp_path / "run2", fmu_dir=fmu_dir, timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "harbor.polygon has 1,000,000 vertices; the limit is 2,000 (messages.scenario.MAX_HARBOR_VERTICES)" in res.stdout


def test_count_limits_hold_for_the_api_and_the_command_line(berth_run, fmu_dir, tmp_path):
    toml = _with_harbor(tmp_path / "many.toml", 2001)
    assert toml.stat().st_size < 1 << 20
    with pytest.raises(ScenarioError, match=rf"{re.escape(str(toml))}: harbor.polygon has 2,001 vertices; the limit "
                                            r"is 2,000 \(messages.scenario.MAX_HARBOR_VERTICES\)"):
        berth_run(toml)
    res = berth("run", toml, fmu_dir=fmu_dir, timeout=120)
    assert res.returncode == 2 and "harbor.polygon has 2,001 vertices" in res.stdout, res.stdout + res.stderr


# -- broken FMUs ---------------------------------------------------------------------------------------------

def _rewrite(src, dst, edit):
    """Copy FMU ``src`` to ``dst``, passing each member's bytes through ``edit(name, data)``."""
    with zipfile.ZipFile(src) as zi, zipfile.ZipFile(dst, "w") as zo:
        for info in zi.infolist():
            zo.writestr(info, edit(info.filename, zi.read(info)))
    return dst


@pytest.fixture(scope="module")
def broken_fmus(fmu_dir, tmp_path_factory):
    d = tmp_path_factory.mktemp("broken")
    native = fmu_dir / "native" / "MilliAmpere.fmu"
    so = "binaries/linux64/MilliAmpere.so"
    out = {
        "garbage": _rewrite(native, d / "Garbage.fmu", lambda n, b: b"not a shared library\n" * 8 if n == so else b),
        "truncated": _rewrite(native, d / "Truncated.fmu", lambda n, b: b[: len(b) // 3] if n == so else b),
    }
    build_holding_plant(d, "Plain")
    script = "resources/plain.py"
    out["import_error"] = _rewrite(d / "Plain.fmu", d / "ImportError.fmu", lambda n, b: (
        b"import berth_no_such_module  # a dependency the host does not have\n" + b if n == script else b))
    out["crash_on_load"] = _rewrite(d / "Plain.fmu", d / "CrashOnLoad.fmu", lambda n, b: (
        b"import ctypes\nctypes.string_at(0)  # a segmentation fault while the FMU is instantiated\n" + b
        if n == script else b))
    return out


EXPECTED = {
    "garbage": "cannot load its shared library binaries/linux64/MilliAmpere.so: invalid ELF header",
    "truncated": "cannot load its shared library binaries/linux64/MilliAmpere.so: truncated: ",
    "import_error": ("cannot instantiate it: fmi2Instantiate returned no instance; the FMU logged: [FATAL] Fatal py "
                     "exception encountered: [ctor] findClass ModuleNotFoundError(\"No module named "
                     "'berth_no_such_module'\")"),
}


@pytest.mark.parametrize("where", ["in_process", "process"])
@pytest.mark.parametrize("kind", list(EXPECTED))
def test_a_broken_fmu_is_refused_with_its_cause(berth_run, broken_fmus, kind, where, tmp_path):
    fmu = broken_fmus[kind]
    run_id = f"broken-{kind.replace('_', '-')}-{where.replace('_', '-')}"
    with pytest.raises(PlantConfigError) as info:
        berth_run(HOLD, plant=fmu, plant_place=where, run_id=run_id)
    msg = str(info.value)
    assert msg.startswith(f"{HOLD}: FMU "), msg
    assert str(fmu) in msg and EXPECTED[kind] in msg, msg
    assert "\n" not in msg
    s = summary(tmp_path / run_id)
    assert s["exit_reason"] == "bad_fmu" and s["failure"] == msg
    console = (tmp_path / run_id / "console.log").read_text()
    assert "Traceback" not in console, console


def test_a_broken_fmu_exits_2_on_the_command_line_and_leaves_the_working_directory_alone(broken_fmus, fmu_dir,
                                                                                        tmp_path):
    # a relative --out: fmpy changes into the library's folder to load it and stayed there when that failed,
    # so the summary went to the wrong place (or nowhere)
    res = berth("run", HOLD, "--fmu", broken_fmus["truncated"], "--plant", "in_process", "--out", "rel/run",
                fmu_dir=fmu_dir, cwd=tmp_path, timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    assert f"FMU 'MilliAmpere' ({broken_fmus['truncated']}): cannot load its shared library" in res.stdout
    assert summary(tmp_path / "rel" / "run")["exit_reason"] == "bad_fmu"


def test_a_plant_process_that_crashes_while_loading_its_fmu_exits_2(broken_fmus, fmu_dir, tmp_path):
    out = tmp_path / "run"
    res = berth("run", HOLD, "--fmu", broken_fmus["crash_on_load"], "--plant", "process", "--out", out,
                fmu_dir=fmu_dir, timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    assert (f"FMU {broken_fmus['crash_on_load']}: the plant participant died while loading or instantiating it, "
            "before its first sample") in res.stdout
    assert "signal 11" in res.stdout and str(out / "plant.log") in res.stdout
    s = summary(out)
    assert s["exit_reason"] == "bad_fmu"
    plant_log = (out / "plant.log").read_text()
    assert "Segmentation fault" in plant_log and "in instantiate" in plant_log  # faulthandler's stack
