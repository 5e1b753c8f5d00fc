"""``berth run --view-connect URL``: every process's data reaches a Rerun viewer while the run goes, in lockstep
and in realtime, and the run's recording.rrd is still complete; a viewer that is unreachable or goes away
mid-run never fails the run. The viewer here is the rerun CLI's own gRPC server saving what it receives
(``rerun --bind 127.0.0.1 --port P --save live.rrd``), read back while the run goes."""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest

from _berth import ROOT, berth_popen, read_recording, summary, trajectory

pytestmark = pytest.mark.integration

OPEN = ROOT / "scenarios" / "milliampere_open_harbor.toml"


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def viewer(tmp_path):
    """(url, the file it saves into, the process): a headless Rerun gRPC server, stopped after the test."""
    from messages.recording import rerun_cli

    port = free_port()
    saved = tmp_path / "live.rrd"
    proc = subprocess.Popen([*rerun_cli(), "--bind", "127.0.0.1", "--port", str(port), "--save", str(saved)],
                            stdout=open(tmp_path / "viewer.log", "w"), stderr=subprocess.STDOUT,
                            start_new_session=True)
    deadline = time.monotonic() + 30
    while True:
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            break
        except OSError:
            assert time.monotonic() < deadline, "the rerun gRPC server did not start"
            time.sleep(0.1)
    yield f"rerun+http://127.0.0.1:{port}/proxy", saved, proc
    stop(proc)


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGTERM)  # the venv's rerun is a wrapper around the real binary: the group
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def received(saved: Path) -> dict[str, list]:
    """What the viewer has so far (a file still being written: what is readable of it)."""
    if not saved.is_file() or saved.stat().st_size == 0:
        return {}
    try:
        return read_recording(saved)
    except Exception:
        return {}


def rows(rec: dict[str, list]) -> dict[str, int]:
    return {k: sum(b.num_rows for b in v) for k, v in rec.items() if k != "/__properties"}


def timed_rows(rec: dict[str, list], entity: str) -> int:
    return sum(b.num_rows for b in rec[entity] if "sim_time" in b.schema.names)


def last_time(rec: dict[str, list], entity: str) -> float | None:
    ts = [t for b in rec.get(entity, []) for t in b.column("sim_time").cast("int64").to_pylist()]
    return max(ts) / 1e9 if ts else None


def test_a_lockstep_run_streams_every_process_while_it_runs_and_still_writes_its_recording(tmp_path, fmu_dir, viewer):
    url, saved, _ = viewer
    out = tmp_path / "run"
    proc = berth_popen("run", OPEN, "--max-time", "90", "--out", out, "--view-connect", url, fmu_dir=fmu_dir,
                       log=tmp_path / "console.log")
    live_during = {}
    while proc.poll() is None:
        live_during = received(saved)
        if {"/world/vessel/hull", "/controller/tau/X", "/planner/solve/time_s"} <= live_during.keys():
            break
        time.sleep(0.2)
    running = proc.poll() is None and not (out / "summary.json").exists()
    assert proc.wait(300) == 1, (tmp_path / "console.log").read_text()[-3000:]
    assert running, "no data from the orchestrator, controller and planner reached the viewer while the run went"
    whole = read_recording(out / "recording.rrd")
    deadline = time.monotonic() + 20
    while rows(received(saved)) != rows(whole) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert rows(received(saved)) == rows(whole)  # the viewer got all of it, and recording.rrd is complete
    assert timed_rows(whole, "/world/vessel/hull") == len(trajectory(out))
    assert "live view:" in (out / "run.log").read_text() and "live view stopped" not in (out / "run.log").read_text()


def test_a_realtime_run_reaches_the_viewer_within_a_couple_of_seconds(tmp_path, fmu_dir, viewer):
    """Lag: how far (sim s, = wall s at factor 1) the viewer's newest pose is behind the run's journal."""
    url, saved, _ = viewer
    out = tmp_path / "run"
    proc = berth_popen("run", OPEN, "--max-time", "15", "--pace", "realtime", "--out", out, "--view-connect", url,
                       fmu_dir=fmu_dir, log=tmp_path / "console.log")
    lags = []
    while proc.poll() is None:
        journal = out / "trajectory.csv"
        rec = received(saved)
        if journal.is_file():
            lines = journal.read_text().splitlines()
            t_run = float(lines[-1].split(",")[0]) if len(lines) > 1 else None
            t_live = last_time(rec, "/plots/eta/x")
            if t_run is not None and t_run > 3.0 and proc.poll() is None:
                lags.append(t_run - (t_live or 0.0))  # nothing yet: all of it behind
        time.sleep(0.5)
    assert proc.wait(120) == 1, (tmp_path / "console.log").read_text()[-3000:]
    assert summary(out)["pace"].startswith("realtime")
    assert len(lags) >= 5, lags
    lags.sort()
    print(f"live view lag in realtime: median {lags[len(lags) // 2]:.2f} s, max {lags[-1]:.2f} s over {len(lags)} "
          "samples")
    assert lags[len(lags) // 2] <= 2.5, lags  # segments at least every wall second (LIVE_FLUSH_S), not every 10 s


def test_a_viewer_that_goes_away_mid_run_does_not_fail_the_run(tmp_path, fmu_dir, viewer):
    url, saved, server = viewer
    out = tmp_path / "run"
    # paced (12 s of wall time) so that the viewer goes away mid-run: in lockstep the 120 s run can end (about
    # 2 s) before the viewer has saved the first hull and been stopped, and then nothing fails to send
    proc = berth_popen("run", OPEN, "--max-time", "120", "--pace", "realtime:10", "--out", out, "--view-connect", url,
                       fmu_dir=fmu_dir, log=tmp_path / "console.log")
    while proc.poll() is None and "/world/vessel/hull" not in received(saved):
        time.sleep(0.1)
    assert proc.poll() is None, "the run ended before the viewer was stopped"
    stop(server)  # the engineer closes the viewer
    assert proc.wait(300) == 1, (tmp_path / "console.log").read_text()[-3000:]
    s = summary(out)
    assert s["exit_reason"] == "time_limit" and s["sim_time_s"] == pytest.approx(120.0)
    log = (out / "run.log").read_text()
    assert "live view stopped" in log and "the run goes on" in log
    whole = read_recording(out / "recording.rrd")
    assert timed_rows(whole, "/world/vessel/hull") == len(trajectory(out)) == 1201


def test_an_unreachable_viewer_and_no_display_are_warnings(tmp_path, monkeypatch, caplog):
    from messages.recording import LIVE_FLUSH_ENV, LIVE_VIEW_ENV, live_view_from_env

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.delenv(LIVE_FLUSH_ENV, raising=False)
    monkeypatch.setenv(LIVE_VIEW_ENV, "spawn")
    assert live_view_from_env("r") is None
    assert "no display to open a viewer on" in caplog.text and "--view-connect" in caplog.text
    assert LIVE_FLUSH_ENV not in os.environ  # nothing watches: segments as without a view
    monkeypatch.setenv(LIVE_VIEW_ENV, "not a url")
    assert live_view_from_env("r") is None and "rerun+http://HOST:PORT/proxy" in caplog.text


def test_view_connect_checks_the_address_before_anything_runs(tmp_path, fmu_dir):
    from _berth import berth

    res = berth("run", OPEN, "--out", tmp_path / "run", "--view-connect", "localhost:9876", fmu_dir=fmu_dir)
    assert res.returncode == 2 and "rerun+http://HOST:PORT/proxy" in res.stderr
    assert not (tmp_path / "run").exists()
