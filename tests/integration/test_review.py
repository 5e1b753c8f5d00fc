"""``berth review`` and ``berth compare`` on fresh real runs: the figures, the table, the web viewer (served, and
opened in headless Chromium where Debian's chromium and chromium-driver are installed: ``make browser``).

Runs, once per module (lockstep, ~40 s of CPU in all on this machine): the milliAmpere past three obstacles with
method A and with method B (both dock), and the Northern Clipper station keeping (no planner, azimuth thrusters);
for the web viewer, the first 60 s of method A. The browser test took 37-108 s here (3 of 3 passed, the wasm
viewer's start-up on a software GPU on a loaded 2-core machine): it is ``serial``.
"""
from __future__ import annotations

import csv
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from _berth import ROOT, berth, env_for, explain, run_once
from _browser import Browser, free_port, listening, needs_browser

pytestmark = [pytest.mark.integration, pytest.mark.slow]

S = ROOT / "scenarios"
sys.path.insert(0, str(ROOT / "tests" / "unit"))
from test_figures import assert_not_blank  # noqa: E402  (the one definition of "not blank")


@pytest.fixture(scope="module")
def runs(tmp_path_factory, fmu_dir) -> dict[str, Path]:
    base = tmp_path_factory.mktemp("review")
    out = {}
    for name, scenario, changes in (("A", "milliampere_obstacles_closed_loop.toml", {"method": "A"}),
                                    ("B", "milliampere_obstacles_closed_loop.toml", {"method": "B"}),
                                    ("sk", "clipper_station_keeping.toml", {})):
        (base / name).mkdir()
        r = run_once(base / name, S / scenario, fmu_dir=fmu_dir, **changes)
        assert r.exit_code == 0, explain(r)
        out[name] = r.run_dir
    return out


def _figures(res: subprocess.CompletedProcess) -> dict[str, str]:
    """name -> path or 'skipped: why', from ``berth review --png``'s lines."""
    return dict(line.split(": ", 1) for line in res.stdout.splitlines() if ": " in line)


@pytest.mark.parametrize("method", ["A", "B"])
def test_review_png_of_a_docking_run(runs, fmu_dir, method):
    run_dir = runs[method]
    res = berth("review", run_dir, "--png", fmu_dir=fmu_dir, check_rc=0)
    got = _figures(res)
    assert sorted(got) == ["eta", "nu", "solves", "tau", "trajectory"], res.stdout
    for name, path in got.items():
        assert path == str(run_dir / "figures" / f"{name}.png")
        assert_not_blank(Path(path))
    import matplotlib.pyplot as plt

    from berth import figures

    run = figures.load_run(run_dir)
    fig = figures.figure_trajectory(run)
    ax = fig.axes[0]
    poly = np.asarray(run.scenario.harbor.polygon)
    assert ax.get_xlim()[0] <= poly[:, 1].min() and ax.get_xlim()[1] >= poly[:, 1].max()
    assert ax.get_ylim()[0] <= poly[:, 0].min() and ax.get_ylim()[1] >= poly[:, 0].max()
    track = next(line for line in ax.get_lines() if line.get_label() == "simulated track")
    np.testing.assert_allclose(track.get_ydata(), run.eta[:, 0])  # north up: x on the vertical axis
    labels = {h.get_label() for h in ax.get_legend().legend_handles}
    # the route each method searched, read back from this run's recording
    want = "route (method A)" if method == "A" else "road-map path (method B)"
    assert any(lab.startswith(want) for lab in labels), labels
    assert "waypoints" in labels and "first plan (t = 0 s)" in labels
    plt.close(fig)
    # the solves figure holds every solve the summary counts
    from messages.recording import ENTITY

    rec = run.recording
    t, s = rec.scalars(f"{ENTITY.solve}/time_s")
    assert int((s > 0).sum()) == run.summary["planner"]["solves"]
    # what is read back from the recording is in harbor coordinates (x north, y east), as the journal: the first
    # plan starts at the start pose
    first_plan = rec.strips(ENTITY.plan_path)[0][1][0]
    assert np.hypot(*(first_plan[0] - np.asarray(run.scenario.start.pose[:2]))) < 0.5, first_plan[0]


def test_review_png_of_station_keeping(runs, fmu_dir):
    run_dir = runs["sk"]
    got = _figures(berth("review", run_dir, "--png", fmu_dir=fmu_dir, check_rc=0))
    assert got["solves"] == "skipped: no planner in this run (control only)"
    assert not (run_dir / "figures" / "solves.png").exists()
    for name in ("trajectory", "eta", "nu", "tau"):
        assert_not_blank(Path(got[name]))
    import matplotlib.pyplot as plt

    from berth import figures

    fig = figures.figure_tau(figures.load_run(run_dir))
    ylabels = [ax.get_ylabel() for ax in fig.axes]
    assert ylabels[:3] == ["X (N)", "Y (N)", "N (N·m)"] and ylabels[-1] == "azimuth (deg)", ylabels
    plt.close(fig)


def test_compare_a_and_b(runs, fmu_dir, tmp_path):
    out = tmp_path / "cmp"
    res = berth("compare", runs["A"], runs["B"], "--out", out, fmu_dir=fmu_dir, check_rc=0)
    assert "different harbors" not in res.stdout
    with open(out / "compare.csv") as fh:
        rows = list(csv.DictReader(fh))
    for row, key in zip(rows, ("A", "B")):
        s = json.loads((runs[key] / "summary.json").read_text())
        assert row["method"] == key == s["planner"]["method"]
        assert row["exit_reason"] == "docked" and float(row["time_to_target_s"]) == s["time_to_target_s"]
        assert float(row["min_clearance_m"]) == s["min_clearance_m"]
        assert int(row["solves"]) == s["planner"]["solves"]
        assert float(row["solve_p95_s"]) == s["planner"]["solve_time_s"]["p95"]
    assert_not_blank(out / "trajectories.png")


def _read_until(proc: subprocess.Popen, prefix: str, timeout: float) -> tuple[str, list[str]]:
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if line.startswith(prefix):
            return line.strip(), lines
    raise AssertionError(f"no line starting {prefix!r} within {timeout} s: {lines}")


@pytest.fixture(scope="module")
def web_run(tmp_path_factory, fmu_dir) -> Path:
    """A short run of its own for the web viewer (the first 60 s of method A past the obstacles: ~3 s of CPU), so
    the serial browser test does not run the three scenarios of ``runs`` again in its own process."""
    base = tmp_path_factory.mktemp("web")
    r = run_once(base, S / "milliampere_obstacles_closed_loop.toml", fmu_dir=fmu_dir, method="A", max_time_s=60)
    assert r.exit_reason == "time_limit" and (r.run_dir / "recording.rrd").is_file(), explain(r)
    return r.run_dir


@pytest.fixture
def served(web_run, fmu_dir):
    """``berth review RUN --web`` serving ``web_run``: (process, url, web port, gRPC port); stopped after."""
    web, grpc = free_port(), free_port()
    proc = subprocess.Popen([sys.executable, "-m", "berth.cli", "review", str(web_run), "--web", "--port", str(web),
                             "--grpc-port", str(grpc)], cwd=ROOT, env=env_for(fmu_dir), stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        url, _ = _read_until(proc, "open ", 60)
        yield proc, url.split(" ", 1)[1], web, grpc
    finally:
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
        _kill_viewers_on(web)  # whatever happened above, no viewer of this test outlives it


def _kill_viewers_on(port: int) -> None:
    """SIGKILL every process serving the web viewer on ``port`` (a test that failed may leave one behind; it is in
    a session of its own, which no signal to ``berth review`` reaches once that is gone)."""
    for pid in os.listdir("/proc"):
        if not pid.isdigit():
            continue
        try:
            cmd = (Path("/proc") / pid / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"--web-viewer" in cmd and str(port).encode() in cmd:
            try:
                os.kill(int(pid), signal.SIGKILL)
            except OSError:
                pass


def test_review_web_serves_on_localhost_and_ctrl_c_stops_it(served):
    proc, url, web, grpc = served
    assert url == f"http://localhost:{web}?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A{grpc}%2Fproxy"
    page = urllib.request.urlopen(f"http://127.0.0.1:{web}/", timeout=10).read().decode()
    assert "Rerun" in page and "<canvas" in page
    out = subprocess.run(["ss", "-ltn"], capture_output=True, text=True).stdout if shutil.which("ss") else ""
    for port in (web, grpc):
        assert listening(port)
        if out:  # bound to 127.0.0.1, not 0.0.0.0
            assert f"127.0.0.1:{port} " in out and f"0.0.0.0:{port} " not in out, out
    proc.send_signal(signal.SIGINT)
    try:  # ~0.3 s here; started with SIGINT ignored (an xdist worker) it once did not stop at all
        rest = proc.communicate(timeout=60)[0]
    except subprocess.TimeoutExpired:
        tree = subprocess.run(["ps", "-o", "pid,ppid,stat,etime,cmd", "--ppid", str(proc.pid), "-p", str(proc.pid)],
                              capture_output=True, text=True).stdout
        log = Path(proc.args[4]) / "review-web.log"  # berth.cli review RUN_DIR ...
        raise AssertionError(f"berth review --web did not stop within 60 s of Ctrl-C:\n{tree}\n"
                             f"{log.read_text()[-1500:] if log.is_file() else ''}") from None
    assert proc.returncode == 0 and "stopped" in rest
    time.sleep(0.5)
    assert not listening(web) and not listening(grpc)  # the viewer binary went with it


@pytest.mark.serial  # a browser with a software GPU on 2 cores: nothing beside it
@needs_browser
def test_review_web_shows_the_recording_in_headless_chromium(served, tmp_path):
    _, url, _, _ = served
    with Browser(tmp_path / "profile") as browser:
        browser.get(url)
        # the viewer's wasm takes ~30 s to start with a software GPU here (FACTS.md): wait for the canvas and then
        # for the recording to be drawn (a screenshot that is neither uniform nor the loading screen)
        deadline = time.monotonic() + 150
        img = None
        while time.monotonic() < deadline:
            state = browser.js("const c = document.querySelector('canvas');"
                               "return {canvas: !!c, w: c ? c.width : 0, h: c ? c.height : 0,"
                               " text: document.body.innerText.slice(0, 400)};")
            if state["canvas"] and state["w"] > 300 and state["h"] > 300:
                shot = browser.screenshot(tmp_path / "viewer.png").astype(np.int64)
                flat = shot.reshape(-1, 3)
                if len(np.unique(flat[:, 0] << 16 | flat[:, 1] << 8 | flat[:, 2])) > 200:
                    img = shot
                    break
            time.sleep(3)
        assert img is not None, f"the viewer did not draw within 150 s: {state}; last screenshot {tmp_path / 'viewer.png'}"
        text = browser.js("return document.body.innerText;") or ""
        assert "error" not in text.lower(), text[:500]
    # the map (the blueprint's left panel) shows the recording in colour: harbor, obstacles, plan, track; the
    # viewer's own chrome, its welcome and loading screens are grey (measured: 16,833 coloured pixels in the
    # map of method A's whole docking run in a 1280 x 800 window)
    h, w = img.shape[:2]
    panel = img[int(0.08 * h):int(0.92 * h), :int(0.6 * w)]
    coloured = int(((panel.max(axis=-1) - panel.min(axis=-1)) > 60).sum())
    assert coloured > 3000, f"only {coloured} coloured pixels in the map panel: {tmp_path / 'viewer.png'}"
