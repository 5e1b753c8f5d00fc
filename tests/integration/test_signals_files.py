"""Signals, disks and run ids (issue 12, parts 2-4), with real processes: one run per run directory and per run
id on a network, a reused run directory holds only the new run, a second interrupt forces a fast exit that still
writes the summary, participants leave within 2 s of losing their orchestrator, a frozen participant is killed at
once, an unwritable run directory is refused before anything runs, and a full disk ends a run cleanly."""
from __future__ import annotations

import errno
import json
import os
import re
import signal
import subprocess
import time
from datetime import datetime
from pathlib import Path

import pytest

from _berth import (ROOT, berth, berth_popen, read_recording, scalar_series, summary, trajectory, wait_for_text,
                    write_scenario)

pytestmark = [pytest.mark.integration, pytest.mark.serial]

MILLI = ROOT / "scenarios" / "milliampere_station_keeping.toml"
PARTIAL = ROOT / "scenarios" / "milliampere_partial_map.toml"  # controller, planner and sensor


def _long(tmp_path: Path) -> Path:
    """Station keeping that only a failure or a signal ends (the hold time exceeds the run)."""
    return write_scenario(tmp_path / "long.toml", MILLI, {"hold_s = 5.0": "hold_s = 100000.0",
                                                          "max_time_s = 300": "max_time_s = 100000"})


def _spawned(out: Path, n: int, timeout: float = 60) -> dict[str, int]:
    """role -> pid of the n participants the orchestrator spawned (from run.log)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        log = (out / "run.log").read_text() if (out / "run.log").exists() else ""
        pids = {m.group(1): int(m.group(2)) for m in re.finditer(r"spawned (\w+) \(pid (\d+)\)", log)}
        if len(pids) >= n:
            return pids
        time.sleep(0.01)
    raise AssertionError(f"{n} participants were not spawned within {timeout} s")


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _orchestrator(launcher: subprocess.Popen) -> int:
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        kids = _children(launcher.pid)
        if kids:
            return kids[0]
        time.sleep(0.01)
    raise AssertionError("no orchestrator child")


def _gone(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] == "Z"
    except OSError:
        return True


def _wait_gone(pids, timeout: float) -> dict[int, float]:
    """pid -> seconds until it was gone; raises naming the ones still there after ``timeout``."""
    t0, gone = time.monotonic(), {}
    while len(gone) < len(pids) and time.monotonic() - t0 < timeout:
        for pid in pids:
            if pid not in gone and _gone(pid):
                gone[pid] = time.monotonic() - t0
        time.sleep(0.01)
    left = [p for p in pids if p not in gone]
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    assert not left, f"still running {timeout} s later: {left} (gone: {gone})"
    return gone


def _cleanup(*procs: subprocess.Popen) -> None:
    for p in procs:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.wait()


def _log_time(log: str, pattern: str) -> float:
    m = re.search(r"^(\d{4}-\d\d-\d\d \d\d:\d\d:\d\d,\d{3}) .*" + pattern, log, re.M)
    assert m, f"{pattern!r} not in run.log"
    return datetime.strptime(m.group(1), "%Y-%m-%d %H:%M:%S,%f").timestamp()


def _written(out: Path) -> dict:
    """The summary, with the trajectory and the recording checked to be there and readable."""
    s = summary(out)
    assert len(trajectory(out)) >= 1
    assert "/world/vessel/hull" in read_recording(out / "recording.rrd")
    return s


def _mount_tmpfs(path: Path, options: str) -> None:
    path.mkdir(parents=True, exist_ok=True)
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(path)], capture_output=True, text=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({(res.stderr or res.stdout).strip() or res.returncode}): "
                    "needs root or CAP_SYS_ADMIN")


def _umount(path: Path) -> None:
    subprocess.run(["umount", "-l", str(path)], capture_output=True)


# ---------------------------------------------------------------------------------------------------------
# One run per run directory and per run id
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_one_run_per_directory_and_run_id_and_a_reused_directory_holds_only_the_new_run(fmu_dir, tmp_path):
    """A second run into a live run's directory fails at once (exit 2); a second orchestrator of the same run id
    on the network the first one listens on refuses (exit 2, naming the run id and who answered) before it
    spawns anything; the first run is unharmed and reaches its target with its participant started by hand.
    Then, as `make demo` does, a run into the finished run's folder: nothing of the old run (its later recording
    segments, a post-mortem marker, its logs) reaches the new run's files."""
    from berth.api import RunSetupError, run
    from messages.bus import free_tcp_endpoint

    endpoint, first_dir = free_tcp_endpoint(), tmp_path / "first"
    first = berth_popen("run", MILLI, "--out", first_dir, "--run-id", "twin", "--no-spawn", "--listen", endpoint,
                        "--max-time", "60", fmu_dir=fmu_dir, log=tmp_path / "first.log")
    ctrl = None
    try:
        wait_for_text(first_dir / "run.log", "waiting for participants")
        t0 = time.monotonic()
        res = berth("run", MILLI, "--out", tmp_path / "second", "--run-id", "twin", "--connect", endpoint,
                    "--secret-file", first_dir / "secret", fmu_dir=fmu_dir, timeout=60)
        assert res.returncode == 2, res.stdout + res.stderr
        assert time.monotonic() - t0 < 10
        line = res.stdout.strip().splitlines()[-1]
        assert line.startswith("berth run: run id 'twin' is in use: another orchestrator") and "pid " in line, line
        assert "Traceback" not in res.stdout + res.stderr
        assert summary(tmp_path / "second")["exit_reason"] == "bad_input"
        assert "spawned" not in (tmp_path / "second" / "run.log").read_text()

        res = berth("run", MILLI, "--out", first_dir, fmu_dir=fmu_dir, timeout=60)
        assert res.returncode == 2
        assert re.search(rf"run directory {re.escape(str(first_dir))} is in use by run twin \(pid {first.pid} on "
                         r"host \S+\)", res.stdout), res.stdout
        with pytest.raises(RunSetupError, match="is in use by run twin"):
            run(MILLI, out_dir=first_dir, fmu_dir=fmu_dir)

        ctrl = berth_popen("controller", "--run", "twin", "--connect", endpoint, "--secret-file",
                           first_dir / "secret", fmu_dir=fmu_dir, log=tmp_path / "controller.log")
        assert first.wait(timeout=120) == 0, (tmp_path / "first.log").read_text()
        assert ctrl.wait(timeout=30) == 0
    finally:
        _cleanup(first, *([ctrl] if ctrl else []))
    s = summary(first_dir)
    assert s["reached"] and s["exit_reason"] == "reached"

    assert (first_dir / "parts" / "orchestrator-00001.rrd").is_file()
    (first_dir / "postmortem.json").write_text(json.dumps({"kind": "plant_lost", "message": "stale"}))
    (first_dir / "plant.log").write_text("stale\n")
    with pytest.raises(RunSetupError, match=r"holds run twin: remove it, choose another --out / out_dir, or run it "
                                            r"again in place with --run-id twin"):
        run(MILLI, out_dir=first_dir, fmu_dir=fmu_dir, max_time_s=1)  # another run id: nothing is lost
    again = run(MILLI, out_dir=first_dir, run_id="twin", fmu_dir=fmu_dir, max_time_s=1, stdout=tmp_path / "again.log")
    assert again.exit_code == 1 and again.summary["steps"] == 10
    assert sorted(p.name for p in (first_dir / "parts").glob("*.rrd")) == ["controller-00000.rrd",
                                                                             "orchestrator-00000.rrd"]
    assert not (first_dir / "postmortem.json").exists() and not (first_dir / "plant.log").exists()
    assert again.summary["recording"]["segments"] == 2
    t, _ = scalar_series(read_recording(first_dir / "recording.rrd"), "/plots/eta/x")
    assert t.max() <= 1.0 + 1e-9, t.max()
    assert len(again.trajectory) == 11
    events = [json.loads(line) for line in (first_dir / "events.jsonl").read_text().splitlines()]
    assert [e["kind"] for e in events] == ["run_started", "time_limit", "run_end"]
    assert "waiting for participants started by hand" not in (first_dir / "run.log").read_text()  # the old log


# ---------------------------------------------------------------------------------------------------------
# Signals
# ---------------------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_a_second_ctrl_c_forces_a_fast_exit_that_writes_the_summary(fmu_dir, tmp_path):
    """Ctrl-C twice (SIGINT to the process group) while the orchestrator cannot end the run itself (stopped):
    the second kills it and `berth run` writes the summary, trajectory and recording from its journal, exit 3."""
    out = tmp_path / "run"
    proc = berth_popen("run", _long(tmp_path), "--out", out, fmu_dir=fmu_dir, log=tmp_path / "o.log")
    try:
        pids = _spawned(out, 1)
        wait_for_text(out / "run.log", "run_started")
        time.sleep(0.5)
        orch = _orchestrator(proc)
        os.kill(orch, signal.SIGSTOP)
        os.killpg(proc.pid, signal.SIGINT)
        time.sleep(0.3)
        assert proc.poll() is None  # the first one waits for the orchestrator
        t0 = time.monotonic()
        os.killpg(proc.pid, signal.SIGINT)
        rc = proc.wait(timeout=30)
        took = time.monotonic() - t0
        gone = _wait_gone(list(pids.values()), timeout=3.0)
    finally:
        _cleanup(proc)
    print(f"second SIGINT -> exit {took:.2f} s; participants gone {max(gone.values()):.2f} s after")
    assert rc == 3, (tmp_path / "o.log").read_text()
    assert took < 5.0
    s = _written(out)
    assert s["exit_reason"] == "interrupted" and "forced" in s["failure"], s["failure"]
    assert s["steps"] > 0 and len(trajectory(out)) == s["steps"] + 1
    assert "Traceback" not in (tmp_path / "o.log").read_text()


def test_sigterm_at_startup_ends_the_run_and_its_participants(fmu_dir, tmp_path):
    """A SIGTERM while the participants are still starting: interrupted (exit 3) with the summary written, and
    no participant left behind."""
    out = tmp_path / "run"
    proc = berth_popen("run", _long(tmp_path), "--out", out, fmu_dir=fmu_dir, log=tmp_path / "o.log")
    try:
        pids = _spawned(out, 1)
        proc.send_signal(signal.SIGTERM)
        rc = proc.wait(timeout=30)
        _wait_gone(list(pids.values()), timeout=3.0)
    finally:
        _cleanup(proc)
    assert rc == 3, (tmp_path / "o.log").read_text()
    s = summary(out)
    assert s["exit_reason"] == "interrupted" and s["steps"] == 0
    assert "run_started" not in [e["kind"] for e in s["events"]]


@pytest.mark.slow
@pytest.mark.parametrize("phase", ["startup", "running"])
def test_participants_leave_within_2_s_of_losing_the_orchestrator(phase, fmu_dir, tmp_path):
    """The orchestrator killed (SIGKILL) right after it spawned the controller, planner and sensor (they are
    still importing and joining), or mid-run: each participant is gone within 2 s, and `berth run` still writes
    the summary."""
    out = tmp_path / "run"
    proc = berth_popen("run", PARTIAL, "--out", out, fmu_dir=fmu_dir, log=tmp_path / "o.log")
    try:
        pids = _spawned(out, 3)
        if phase == "running":
            wait_for_text(out / "run.log", "run_started")
            time.sleep(0.5)
        os.kill(_orchestrator(proc), signal.SIGKILL)
        gone = _wait_gone(list(pids.values()), timeout=3.0)
        rc = proc.wait(timeout=30)
    finally:
        _cleanup(proc)
    print(f"{phase}: participants gone after " + ", ".join(f"{r} {gone[p]:.2f} s" for r, p in pids.items()))
    assert max(gone.values()) < 2.0, gone
    assert rc == 3
    assert summary(out)["exit_reason"] == "plant_lost"  # the in-process plant died with the orchestrator


@pytest.mark.slow
def test_a_frozen_participant_is_killed_and_the_run_ends_within_3_s(fmu_dir, tmp_path):
    """SIGSTOP the controller mid-run: its lease runs out (2 s), it is reported lost, killed, and not waited
    for: the run ends with everything written within 3 s of the detection."""
    out = tmp_path / "run"
    proc = berth_popen("run", _long(tmp_path), "--out", out, fmu_dir=fmu_dir, log=tmp_path / "o.log")
    pid = None
    try:
        pid = _spawned(out, 1)["controller"]
        wait_for_text(out / "run.log", "run_started")
        time.sleep(0.5)
        os.kill(pid, signal.SIGSTOP)
        rc = proc.wait(timeout=60)
        exited = time.time()
        _wait_gone([pid], timeout=1.0)
    finally:
        _cleanup(proc)
    assert rc == 3
    log = (out / "run.log").read_text()
    detected = _log_time(log, r"event participant_(lost|stalled)")
    print(f"frozen controller: detection -> process exit {exited - detected:.2f} s")
    assert exited - detected < 3.0
    s = _written(out)
    assert s["exit_reason"] in ("participant_lost", "participant_stalled") and "controller" in s["failure"]
    assert len(trajectory(out)) == s["steps"] + 1


# ---------------------------------------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------------------------------------
def test_an_unwritable_run_directory_is_refused_before_anything_runs(fmu_dir, tmp_path):
    """exit 2 and one line, no traceback: a path under a regular file, and a read-only file system (a read-only
    tmpfs; chmod stops nobody when the tests run as root)."""
    (tmp_path / "file").write_text("")
    res = berth("run", MILLI, "--out", tmp_path / "file" / "run", fmu_dir=fmu_dir)
    assert res.returncode == 2
    assert res.stdout.strip() == (f"berth run: run directory {tmp_path / 'file' / 'run'}: Not a directory (choose "
                                  "another with --out / out_dir)"), res.stdout
    assert "Traceback" not in res.stderr
    ro = tmp_path / "ro"
    _mount_tmpfs(ro, "size=64k,ro")
    try:
        res = berth("run", MILLI, "--out", ro, fmu_dir=fmu_dir)
        assert res.returncode == 2, res.stdout + res.stderr
        assert res.stdout.strip() == (f"berth run: run directory {ro}: not writable: Read-only file system "
                                      "(choose another with --out / out_dir)"), res.stdout
        assert "Traceback" not in res.stderr and not list(ro.iterdir())
    finally:
        _umount(ro)


def test_a_summary_that_does_not_fit_leaves_no_file_cut_short(tmp_path):
    """write_atomic on a full disk: ENOSPC, the file it replaces stays whole, no temporary file stays behind."""
    from orchestrator.run import write_atomic

    disk = tmp_path / "disk"
    _mount_tmpfs(disk, "size=16k")
    try:
        write_atomic(disk / "summary.json", '{"old": true}\n')
        with pytest.raises(OSError) as err:
            write_atomic(disk / "summary.json", "x" * 64 * 1024)
        assert err.value.errno == errno.ENOSPC
        assert (disk / "summary.json").read_text() == '{"old": true}\n'
        assert [p.name for p in disk.iterdir()] == ["summary.json"]
    finally:
        _umount(disk)


@pytest.mark.slow
def test_a_full_disk_ends_the_run_with_exit_3_and_keeps_what_was_written(fmu_dir, tmp_path):
    """A run into a 300 kB tmpfs fills it: the run ends at once (exit 3, disk_full) with a clear message and no
    traceback, summary.json is whole (the run's reserve makes room for it), trajectory.csv holds complete lines,
    the recording's segments stay in parts/, and no process is left."""
    disk = tmp_path / "disk"
    _mount_tmpfs(disk, "size=300k")
    out = disk / "run"
    try:
        proc = berth_popen("run", _long(tmp_path), "--out", out, fmu_dir=fmu_dir, log=tmp_path / "o.log")
        try:
            pids = _spawned(out, 1)
            rc = proc.wait(timeout=60)
            _wait_gone(list(pids.values()), timeout=3.0)
        finally:
            _cleanup(proc)
        console = (tmp_path / "o.log").read_text()
        assert rc == 3, console
        assert "Traceback" not in console and "Logging error" not in console, console
        assert re.search(r"^berth run: disk full while writing \S+ in .*: the run's journal "
                         r"events.jsonl/trajectory.csv hold what was written", console, re.M), console
        for name in ("summary.json", "trajectory.csv"):
            assert not (out / name).exists() or (out / name).stat().st_size > 0, name
        s = summary(out)
        assert s["exit_reason"] == "disk_full" and s["failure"].startswith("disk full while writing")
        assert s["recording"]["path"] is None and "parts" in s["recording"]["error"]
        rows = (out / "trajectory.csv").read_text()
        assert rows.endswith("\n") and len(trajectory(out)) > 10
        assert all((out / "parts" / p).stat().st_size > 0 for p in os.listdir(out / "parts") if p.endswith(".rrd"))
        assert not list(out.glob(".*.tmp*")) and not (out / ".reserve").exists()
    finally:
        _umount(disk)
