"""The sensor's ground truth and detections: hidden obstacles revealed exactly at the range, moving obstacles
on sim time."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from messages.scenario import load_scenario
from messages.types import VesselState
from messages.world import obstacle_polygon_at, obstacle_velocity_at
from sensor.process import SensorLoop

ROOT = Path(__file__).resolve().parents[2]
PARTIAL = load_scenario(ROOT / "scenarios" / "milliampere_partial_map.toml")


def _state(step, x, y, dt=0.1):
    return VesselState(step=step, t=step * dt, eta=(x, y, 0.0), nu=(0.0, 0.0, 0.0))


def test_moving_obstacle_follows_its_path_on_sim_time():
    boat = PARTIAL.obstacles[3]
    base = np.asarray(boat.polygon)
    # path: [0, 0, 22.5], [37.5, 0, 60], [97.5, 0, 0], [157.5, 0, 60], ... [720, 0, 22.5]
    np.testing.assert_allclose(obstacle_polygon_at(boat, 0.0), base + [0, 22.5])
    np.testing.assert_allclose(obstacle_polygon_at(boat, 7.5), base + [0, 30])
    np.testing.assert_allclose(obstacle_polygon_at(boat, 67.5), base + [0, 30])  # on its way back
    np.testing.assert_allclose(obstacle_polygon_at(boat, 10_000.0), base + [0, 22.5])  # held after the last point
    assert obstacle_velocity_at(boat, 7.5) == (0.0, 1.0)
    assert obstacle_velocity_at(boat, 67.5) == (0.0, -1.0)
    assert obstacle_velocity_at(boat, 10_000.0) == (0.0, 0.0)


def test_constant_velocity_obstacle():
    from dataclasses import replace

    ob = replace(PARTIAL.obstacles[3], path=(), velocity=(0.5, -0.25))
    np.testing.assert_allclose(obstacle_polygon_at(ob, 4.0), np.asarray(ob.polygon) + [2.0, -1.0])


def test_hidden_obstacle_is_revealed_exactly_within_range():
    loop = SensorLoop(PARTIAL)
    hidden = 2  # x 60..70, y 28..42; the vessel at y = 35 sees it at x = 70 + 20
    out, new = loop.detect(_state(10, 90.0 + 1e-6, 35.0))
    assert hidden not in [t.id for t in out.tracks] and hidden not in new
    out, new = loop.detect(_state(20, 90.0, 35.0))
    assert hidden in [t.id for t in out.tracks] and hidden in new
    track = next(t for t in out.tracks if t.id == hidden)
    assert track.kind == "hidden" and track.velocity == (0.0, 0.0)
    np.testing.assert_allclose(track.polygon, PARTIAL.obstacles[hidden].polygon)
    out, new = loop.detect(_state(30, 89.0, 35.0))
    assert hidden in [t.id for t in out.tracks] and hidden not in new  # a detection event only once


def test_moving_obstacle_is_reported_where_it_is_now():
    loop = SensorLoop(PARTIAL)
    t_step = 75  # t = 7.5 s: the boat is 30 m across the harbor, heading east
    out, _ = loop.detect(_state(t_step, 22.0, 40.0))
    boat = next(t for t in out.tracks if t.id == 3)
    np.testing.assert_allclose(boat.polygon, np.asarray(PARTIAL.obstacles[3].polygon) + [0, 30])
    assert boat.velocity == (0.0, 1.0) and boat.t == pytest.approx(7.5)


def test_sensor_answers_only_its_instants_and_repeats_itself():
    loop = SensorLoop(PARTIAL)
    assert loop.on_state(_state(5, 100.0, 35.0)) is None  # not a sensor instant (1 Hz = 10 steps)
    first = loop.on_state(_state(10, 100.0, 35.0))
    again = loop.on_state(_state(10, 100.0, 35.0))
    assert again[0] == first[0] and again[1] == []
