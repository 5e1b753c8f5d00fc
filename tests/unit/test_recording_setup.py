"""messages.recording without processes: the north-up map transform, event levels, the blueprint's panels, the
live-view cut of segments, the viewer address check, and what planner.dynamic records of a prediction."""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

from messages.recording import (COLORS, ENTITY, NORTH_UP, Recorder, check_viewer_url, default_blueprint, event_level,
                                file_sink)
from planner.dynamic import DynamicSettings, PredictPolicy, ellipse_outline
from planner.world import Obstacle, World


def test_north_up_puts_north_up_and_east_right_in_rerun_2d_view():
    """Rerun's 2D view draws x right and y DOWN; the map's transform must send harbor north (x) to screen up
    (0, -1) and east (y) to screen right (1, 0), a rotation (no mirror: a turn to starboard stays clockwise)."""
    m = np.asarray(NORTH_UP)
    assert m @ [1, 0, 0] == pytest.approx([0, -1, 0])  # north: up the screen
    assert m @ [0, 1, 0] == pytest.approx([1, 0, 0])  # east: to the right
    assert np.linalg.det(m) == pytest.approx(1.0)
    # a heading of 90 deg (east) seen on screen: clockwise from north as on a chart
    north, east = m[:2, :2] @ [1, 0], m[:2, :2] @ [0, 1]
    screen_cross = north[0] * east[1] - north[1] * east[0]  # > 0: clockwise on a y-down screen
    assert screen_cross > 0


@pytest.mark.parametrize("kind, level", [("collision", "ERROR"), ("participant_lost", "ERROR"),
                                         ("solve_failed", "WARN"), ("bad_message", "WARN"), ("wait", "WARN"),
                                         ("participant_stalled", "WARN"), ("detection", "INFO"),
                                         ("docked", "INFO"), ("replan", "INFO")])
def test_event_levels(kind, level):
    assert event_level(kind) == level


def _views(node, out=None):
    out = [] if out is None else out
    name = getattr(node, "name", None)
    contents = getattr(node, "contents", None)
    if getattr(node, "root_container", None) is not None:
        _views(node.root_container, out)
    elif isinstance(contents, (list, tuple)) and contents and not isinstance(contents[0], str):
        for c in contents:
            _views(c, out)
    elif name is not None:
        out.append((type(node).__name__, str(name), node))
    return out


def test_blueprint_has_one_unit_per_panel_and_azimuths_only_with_azimuth_commands():
    clipper = {name for _, name, _ in _views(default_blueprint(commands=("f1", "f2", "f3", "alpha1", "alpha2")))}
    for panel in ("Harbor (north up)", "events", "position (m)", "heading (deg)", "surge u, sway v (m/s)",
                  "yaw rate r (deg/s)", "τ X (N): desired, achieved", "τ N (N·m): desired, achieved",
                  "thruster commands", "azimuths (deg)", "solve time (s)", "iterations",
                  "success (1) and failures so far", "solver status"):
        assert panel in clipper
    milliampere = {name for _, name, _ in _views(default_blueprint(commands=("fx1", "fy1", "fx2", "fy2")))}
    assert "azimuths (deg)" not in milliampere and "thruster commands" in milliampere
    plant = {name for _, name, _ in _views(default_blueprint(("hull", "thrusters")))}
    assert {"hull", "thrusters"} <= plant


def test_recorder_cuts_on_sim_time_and_with_a_live_view_on_wall_time(tmp_path):
    seqs = []
    rec = Recorder("r", "orchestrator", lambda data, seq, final: seqs.append(seq), flush_every_s=10.0,
                   flush_wall_s=None)
    assert not rec.due(9.9) and rec.due(10.0)
    live = Recorder("r", "controller", file_sink(tmp_path, "controller"), flush_every_s=10.0, flush_wall_s=0.05)
    assert not live.due(0.1)
    time.sleep(0.06)
    assert live.due(0.1)  # a slow (realtime) run: cut after 50 ms of wall time
    live.flush(0.1)
    assert not live.due(0.2)


def test_live_flush_comes_from_the_environment(monkeypatch, tmp_path):
    monkeypatch.setenv("BERTH_LIVE_FLUSH_S", "1.5")
    assert Recorder("r", "x", file_sink(tmp_path, "x")).flush_wall_s == 1.5
    monkeypatch.delenv("BERTH_LIVE_FLUSH_S")
    assert Recorder("r", "x", file_sink(tmp_path, "x")).flush_wall_s is None


@pytest.mark.parametrize("url", ["localhost:9876", "http://127.0.0.1:9876/proxy", "rerun+http://127.0.0.1:9876/",
                                 "rerun+http://:9876/proxy", "rerun+http://host:port/proxy"])
def test_a_bad_viewer_address_names_the_form_expected(url):
    with pytest.raises(ValueError, match=r"rerun\+http://HOST:PORT/proxy|port is not a number"):
        check_viewer_url(url)
    assert check_viewer_url("rerun+http://10.0.0.5:9876/proxy") == "rerun+http://10.0.0.5:9876/proxy"


class FakeRecorder:
    def __init__(self):
        self.logged: list[tuple[float, str, object]] = []
        self.t = 0.0

    def set_time(self, t):
        self.t = t

    def log(self, path, *entity, static=False):
        self.logged.append((self.t, path, entity[0]))


def test_a_prediction_is_recorded_per_obstacle_and_cleared_when_it_no_longer_constrains():
    hull = np.array([[2.5, 0.0], [1.0, 1.0], [-2.5, 1.0], [-2.5, -1.0], [1.0, -1.0]])
    boat = np.array([[20.0, 2.0], [24.0, 2.0], [24.0, 6.0], [20.0, 6.0]])
    policy = PredictPolicy(hull, DynamicSettings(policy="predict"), 1, [boat])
    world = World(harbor=np.array([[0, 0], [120, 0], [120, 70], [0, 70]], float), dock=np.zeros(3),
                  obstacles=(Obstacle(3, boat, (0.0, 1.0), 0.0, kind="moving"),))
    x0 = np.array([30.0, 4.0, np.pi, 0, 0, 0])
    times = np.linspace(10.0, 70.0, 61)
    policy.spatial(10.0, x0, world, times)
    rec = FakeRecorder()
    policy.record(rec, 10.0)
    paths = [p for _, p, _ in rec.logged]
    assert paths == [f"{ENTITY.prediction}/3/{n}" for n in ("ellipses", "polygons", "centres")]
    ellipses = rec.logged[0][2]
    strips = ellipses.strips.as_arrow_array().to_pylist()
    assert len(strips) == PredictPolicy.RECORDED_BOUNDARIES
    e = policy.ellipses[0]
    assert np.asarray(strips[-1]) == pytest.approx(ellipse_outline(e, len(e.centers) - 1), abs=1e-4)
    assert e.level(np.asarray(strips[-1]), len(e.centers) - 1) == pytest.approx(1.0, abs=1e-4)  # on the ellipse
    centres = np.asarray(rec.logged[2][2].strips.as_arrow_array().to_pylist()[0])
    assert centres[-1, 1] - centres[0, 1] == pytest.approx(60.0, abs=1e-4)  # 60 s at 1 m/s east
    assert list(rec.logged[0][2].colors.as_arrow_array().to_pylist()) == [
        int.from_bytes(bytes(COLORS["predicted"] + [255]), "big")]
    rec.logged.clear()
    far = np.array([110.0, 60.0, np.pi, 0, 0, 0])  # out of sensor range: no ellipse in the next solve
    policy.spatial(20.0, far, world, times + 10.0)
    policy.record(rec, 20.0)
    assert [(t, p, type(e).__name__) for t, p, e in rec.logged] == [(20.0, f"{ENTITY.prediction}/3", "Clear")]
    rec.logged.clear()
    policy.record(rec, 30.0)
    assert rec.logged == []  # cleared once


def test_no_moving_obstacle_no_prediction_entities():
    from planner.dynamic import DynamicPolicy

    rec = FakeRecorder()
    DynamicPolicy(np.array([[1.0, 0], [0, 1], [-1, 0]]), DynamicSettings()).record(rec, 0.0)
    assert rec.logged == []


def test_api_run_refuses_a_bad_viewer_address_before_anything_runs(tmp_path):
    from berth import api

    scenario = Path(__file__).resolve().parents[2] / "scenarios" / "milliampere_station_keeping.toml"
    with pytest.raises(api.RunSetupError, match=r"view='http://example:9876'.*rerun\+http://HOST:PORT/proxy"):
        api.run(scenario, view="http://example:9876", out_dir=tmp_path / "run")
    assert not (tmp_path / "run").exists()
