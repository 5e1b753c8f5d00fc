"""``berth review``: the figures of a run directory (``berth.figures``) and the command's exit codes.

The partial-map run directory is a real run made once per test process (``review_run`` in
tests/unit/conftest.py: ``berth run scenarios/milliampere_partial_map.toml --max-time 45``, method A, a hidden
obstacle seen at 29 s, a moving boat, the time limit at 45 s). ``review_run_open`` (tests/unit/data) is
``scenarios/milliampere_open_harbor.toml --max-time 20`` kept without its recording; regenerate it that way when
the journal changes. tests/integration/test_review.py draws from fresh runs too.
"""
from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from berth import figures, review
from berth.figures import RunDirError, Skip, load_run, write_figures

DATA = Path(__file__).parent / "data"


@pytest.fixture
def run_dir(tmp_path, review_run) -> Path:
    dst = tmp_path / "run"
    shutil.copytree(review_run, dst)
    return dst


@pytest.fixture
def open_run_dir(tmp_path) -> Path:
    dst = tmp_path / "open"
    shutil.copytree(DATA / "review_run_open", dst)
    return dst


def coloured_pixels(path: Path) -> int:
    """Pixels of a saturated colour: the data (axes, ticks, labels and the background are grey or white)."""
    import matplotlib.image as mpimg

    img = mpimg.imread(path)
    assert img.ndim == 3 and img.shape[0] > 200 and img.shape[1] > 300, img.shape
    rgb = (img[..., :3] * 255).astype(int)
    return int(((rgb.max(axis=-1) - rgb.min(axis=-1)) > 60).sum())


def assert_not_blank(path: Path, least: int = 300) -> None:
    """The PNG shows data: many distinct colours, and at least ``least`` pixels in colour (an empty set of axes
    with its title and labels has none; the sparsest figure here, solves.png of 6 plans, has ~850)."""
    import matplotlib.image as mpimg

    rgb = (mpimg.imread(path)[..., :3] * 255).astype(np.int64).reshape(-1, 3)
    colours = len(np.unique(rgb[:, 0] << 16 | rgb[:, 1] << 8 | rgb[:, 2]))
    assert colours > 50, f"{path}: only {colours} colours"
    n = coloured_pixels(path)
    assert n >= least, f"{path}: only {n} pixels in colour: blank?"


def test_png_writes_every_figure_not_blank_and_prints_each_path(run_dir, capsys):
    assert review.main([str(run_dir), "--png"]) == 0
    out = capsys.readouterr().out
    for name in figures.FIGURES:
        path = run_dir / "figures" / f"{name}.png"
        assert f"{name}: {path}" in out
        assert_not_blank(path)


def test_blank_axes_fail_the_blank_check(tmp_path):
    """The check above can fail: a figure with axes, labels and a title but no data."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    ax.set_title("planner solves")
    ax.set_xlabel("sim time (s)")
    ax.set_ylabel("solve time (ms)")
    figures.save(fig, tmp_path / "blank.png")
    with pytest.raises(AssertionError, match="blank"):
        assert_not_blank(tmp_path / "blank.png")


def test_trajectory_is_north_up_over_the_harbor(run_dir):
    import matplotlib.pyplot as plt

    run = load_run(run_dir)
    fig = figures.figure_trajectory(run)
    ax = fig.axes[0]
    poly = np.asarray(run.scenario.harbor.polygon)
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    # the horizontal axis is y (east), the vertical x (north), and both hold the whole harbor
    assert x0 <= poly[:, 1].min() and x1 >= poly[:, 1].max()
    assert y0 <= poly[:, 0].min() and y1 >= poly[:, 0].max()
    assert "east" in ax.get_xlabel() and "north" in ax.get_ylabel()
    assert ax.get_aspect() == 1.0
    track = next(line for line in ax.get_lines() if line.get_label() == "simulated track")
    np.testing.assert_allclose(track.get_xdata(), run.eta[:, 1])
    np.testing.assert_allclose(track.get_ydata(), run.eta[:, 0])
    labels = {h.get_label() for h in ax.get_legend().legend_handles}
    # obstacles by kind, the dock, the route with its waypoints, the first plan, the hull snapshots, start, end
    for want in ("obstacle (known)", "obstacle (hidden until seen)", "moving obstacle's path", "dock", "waypoints",
                 "first plan (t = 0 s)", "hull every 5 s", "start"):
        assert want in labels, labels
    assert any(lab.startswith("route (method A)") for lab in labels), labels
    assert any(lab.startswith("end (45.0 s)") for lab in labels), labels
    texts = [t.get_text() for t in ax.texts]
    assert any("seen at 29 s" in t for t in texts), texts  # the hidden obstacle, with the sensor's detection
    plt.close(fig)


def test_eta_and_nu_panels_are_separate_with_units(run_dir):
    import matplotlib.pyplot as plt

    run = load_run(run_dir)
    fig = figures.figure_eta(run)
    a1, a2 = fig.axes
    assert a1.get_ylabel() == "position (m)" and a2.get_ylabel() == "heading (deg)"
    psi = next(line for line in a2.get_lines() if line.get_label().startswith("ψ"))
    np.testing.assert_allclose(psi.get_ydata(), np.degrees(np.unwrap(run.eta[:, 2])))
    plt.close(fig)
    fig = figures.figure_nu(run)
    a1, a2 = fig.axes
    assert a1.get_ylabel() == "velocity (m/s)" and a2.get_ylabel() == "yaw rate (deg/s)"
    np.testing.assert_allclose(a2.get_lines()[0].get_ydata(), np.degrees(run.nu[:, 2]))
    plt.close(fig)


def test_solves_are_the_recorded_plans_and_match_the_summary(run_dir):
    import matplotlib.pyplot as plt

    from messages.recording import ENTITY

    run = load_run(run_dir)
    rec = run.recording
    t, s = rec.scalars(f"{ENTITY.solve}/time_s")
    solved = s[s > 0]
    pl = run.summary["planner"]
    assert len(solved) == pl["solves"]
    assert math.isclose(float(np.median(solved)), pl["solve_time_s"]["median"], rel_tol=1e-9)
    fig = figures.figure_solves(run)
    a1 = fig.axes[0]
    dots = next(line for line in a1.get_lines() if line.get_label().startswith("solved"))
    np.testing.assert_allclose(np.sort(dots.get_ydata()), np.sort(solved) * 1e3)
    assert a1.get_ylabel() == "solve time (ms)" and fig.axes[1].get_ylabel() == "iterations"
    plt.close(fig)


def test_tau_commanded_against_achieved_and_thrusters(run_dir):
    import matplotlib.pyplot as plt

    run = load_run(run_dir)
    fig = figures.figure_tau(run)
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == ["X (N)", "Y (N)", "N (N·m)", "thrust (N)"]
    lines = {line.get_label() for line in fig.axes[0].get_lines()}
    assert {"X commanded", "X achieved"} <= lines
    assert {line.get_label() for line in fig.axes[3].get_lines()} == {"fx1", "fy1", "fx2", "fy2"}
    plt.close(fig)


def test_without_recording_the_journal_figures_come_and_solves_say_why(open_run_dir, capsys):
    assert not (open_run_dir / "recording.rrd").exists()
    stale = open_run_dir / "figures" / "solves.png"
    stale.parent.mkdir()
    stale.write_bytes(b"a figure of an earlier run")
    assert review.main([str(open_run_dir), "--png"]) == 0
    out = capsys.readouterr().out
    assert "solves: skipped: the solve times are only in the recording" in out and "no recording" in out
    assert not stale.exists()  # never left to pass for this run's
    for name in ("trajectory", "eta", "nu", "tau"):
        assert_not_blank(open_run_dir / "figures" / f"{name}.png")


def test_no_planner_skips_the_solves_with_the_reason(open_run_dir):
    """A station-keeping run has no planner (method none): the solves figure says so (the real station-keeping
    run is in tests/integration/test_review.py)."""
    run = load_run(open_run_dir)
    run.scenario = run.scenario.__class__(**{**run.scenario.__dict__,
                                             "planner": run.scenario.planner.__class__(method="none")})
    with pytest.raises(Skip, match="no planner in this run"):
        figures.figure_solves(run)


def test_figures_go_to_out(run_dir, tmp_path, capsys):
    out = tmp_path / "elsewhere"
    assert review.main([str(run_dir), "--png", "--out", str(out)]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(f"{n}.png" for n in figures.FIGURES)
    assert not (run_dir / "figures").exists()


@pytest.mark.parametrize("breakage, message", [
    ("missing", "no such run directory"),
    ("file", "not a directory"),
    ("no_summary", "no summary.json"),
    ("bad_summary", "summary.json: not valid JSON"),
    ("foreign_summary", "no exit_reason"),
    ("no_scenario", "no scenario.json"),
    ("bad_scenario", "not a run's scenario.json"),
    ("no_trajectory", "no trajectory.csv"),
    ("bad_trajectory", "no column psi"),
    ("empty_trajectory", "no samples"),
])
def test_bad_run_dir_exits_2_with_one_line_naming_it(run_dir, tmp_path, capsys, breakage, message):
    target = run_dir
    if breakage == "missing":
        target = tmp_path / "nowhere"
    elif breakage == "file":
        target = run_dir / "summary.json"
    elif breakage == "no_summary":
        (run_dir / "summary.json").unlink()
    elif breakage == "bad_summary":
        (run_dir / "summary.json").write_text("{not json")
    elif breakage == "foreign_summary":
        (run_dir / "summary.json").write_text(json.dumps({"hello": 1}))
    elif breakage == "no_scenario":
        (run_dir / "scenario.json").unlink()
    elif breakage == "bad_scenario":
        (run_dir / "scenario.json").write_text(json.dumps({"source": "x", "scenario": {"name": 3}}))
    elif breakage == "no_trajectory":
        (run_dir / "trajectory.csv").unlink()
    elif breakage == "bad_trajectory":
        (run_dir / "trajectory.csv").write_text("t,x,y\n0,1,2\n")
    elif breakage == "empty_trajectory":
        header = (run_dir / "trajectory.csv").read_text().splitlines()[0]
        (run_dir / "trajectory.csv").write_text(header + "\n")
    for args in ([str(target), "--png"], [str(target), "--web"], [str(target)]):
        assert review.main(args) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1, err
        assert message in err and str(target) in err, err
    assert not (run_dir / "figures").exists() or breakage in ("file",)


def test_a_row_cut_short_ends_the_trajectory(run_dir):
    text = (run_dir / "trajectory.csv").read_text()
    n = len(text.splitlines()) - 1
    (run_dir / "trajectory.csv").write_text(text + "45.1,1.0,2")  # a run that died mid-row
    assert len(load_run(run_dir).t) == n


def test_viewer_without_display_says_so_and_names_web_and_png(run_dir, monkeypatch, capsys):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert review.main([str(run_dir)]) == 1
    err = capsys.readouterr().err
    assert "no display" in err and f"berth review {run_dir} --web" in err and f"berth review {run_dir} --png" in err


def test_web_and_viewer_need_the_recording(open_run_dir, capsys):
    for args in ([str(open_run_dir), "--web"], [str(open_run_dir)]):
        assert review.main(args) == 2
        err = capsys.readouterr().err
        assert "no recording.rrd" in err and "--png" in err


def test_web_refuses_a_port_in_use(run_dir, capsys):
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        assert review.main([str(run_dir), "--web", "--port", str(port)]) == 2
    assert f"port {port} on 127.0.0.1 is in use" in capsys.readouterr().err


def test_web_url_is_the_one_the_rerun_cli_prints():
    # rerun 0.41: "Hosting a web-viewer at http://127.0.0.1:9471 - connect at
    # http://127.0.0.1:9471?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A9472%2Fproxy"
    assert review.web_url("127.0.0.1", 9471, 9472) == \
        "http://localhost:9471?url=rerun%2Bhttp%3A%2F%2Flocalhost%3A9472%2Fproxy"


def test_out_without_png_is_refused(run_dir, capsys):
    assert review.main([str(run_dir), "--out", "x"]) == 2
    assert "--out goes with --png" in capsys.readouterr().err


@pytest.mark.parametrize("duration, interval", [(45, 5), (150, 5), (208, 10), (505, 20), (683, 30), (6 * 3600, 600)])
def test_snapshot_interval(duration, interval):
    assert figures.snapshot_interval(duration) == interval


def test_snapshot_indices_are_the_samples_at_each_interval():
    t = np.round(np.arange(0, 45.01, 0.1), 10)
    idx = figures.snapshot_indices(t, 10.0)
    np.testing.assert_allclose(t[idx], [0, 10, 20, 30, 40])


def test_load_run_reads_the_journal(run_dir):
    run = load_run(run_dir)
    assert run.scenario.name == "milliampere_partial_map" and run.method == "A"
    assert run.t[0] == 0.0 and math.isclose(run.t[-1], 45.0)
    np.testing.assert_allclose(run.eta[0], run.scenario.start.pose, atol=1e-9)
    assert list(run.commands) == ["fx1", "fy1", "fx2", "fy2"] and run.command_unit("fx1") == "N"
    assert any(e["kind"] == "detection" for e in run.events)


def test_an_unreadable_recording_is_named_and_the_rest_still_draws(run_dir, capsys):
    (run_dir / "recording.rrd").write_bytes(b"not an rrd at all")
    run = load_run(run_dir)
    assert run.recording is None and "unreadable recording" in run.recording_error
    done = {name: (path, why) for name, path, why in write_figures(run)}
    assert done["trajectory"][0] is not None and done["solves"][0] is None
    assert "unreadable recording" in done["solves"][1]


def test_run_dir_error_is_a_value_error():
    assert issubclass(RunDirError, ValueError)
