"""Scenario loading: every shipped scenario loads; bad files name the file, the key and the fix."""
from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from messages.errors import ScenarioError
from messages.scenario import load_scenario, scenario_from_dict, scenario_to_dict

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = sorted((ROOT / "scenarios").glob("*.toml"))

GOOD = """
name = "t"
[vessel]
model = "milliampere"
[harbor]
polygon = [[0, 0], [100, 0], [100, 60], [0, 60]]
[start]
pose = [40.0, 20.0, 0.5]
[dock]
pose = [50.0, 30.0, 0.0]
"""


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_shipped_scenarios_load_and_round_trip(path):
    sc = load_scenario(path)
    assert scenario_from_dict(scenario_to_dict(sc), sc.source) == sc


def _write(tmp_path, text, name="bad.toml"):
    p = tmp_path / name
    p.write_text(textwrap.dedent(text))
    return p


def test_good_minimal_file_gets_defaults(tmp_path):
    sc = load_scenario(_write(tmp_path, GOOD, "good.toml"))
    assert sc.run.step_s == 0.1 and sc.control.rate_hz == 10 and sc.planner.method == "none"
    assert sc.roles == ("controller",)
    assert sc.steps_per_control == 1


@pytest.mark.parametrize(
    "edit, fragments",
    [
        (lambda s: s.replace("[start]", "[start]\nposse = 1"), ["unknown key 'start.posse'", "did you mean 'pose'"]),
        (lambda s: s + "\n[runn]\nstep_s = 0.1\n", ["unknown key 'runn'", "did you mean 'run'"]),
        (lambda s: s.replace('name = "t"', ""), ["missing key 'name'", "add it"]),
        (lambda s: s.replace("pose = [40.0, 20.0, 0.5]", 'pose = "here"'), ["start.pose must be a list of 3 numbers"]),
        (lambda s: s.replace("pose = [40.0, 20.0, 0.5]", "pose = [40.0, 20.0]"), ["start.pose must have 3 elements"]),
        (lambda s: s.replace("pose = [40.0, 20.0, 0.5]", "pose = [140.0, 20.0, 0.5]"),
         ["start.pose", "outside harbor.polygon"]),
        (lambda s: s.replace("pose = [50.0, 30.0, 0.0]", "pose = [1.0, 30.0, 0.0]"),
         ["dock.pose", "partly outside harbor.polygon"]),
        (lambda s: s.replace('model = "milliampere"', 'model = "titanic"'),
         ["vessel.model = 'titanic' is not one of", "'milliampere'"]),
        (lambda s: s.replace("[[0, 0], [100, 0], [100, 60], [0, 60]]", "[[0, 0], [100, 0], [50, 20], [100, 60], [0, 60]]")
         + '\n[planner]\nmethod = "direct"\n', ["harbor.polygon is not convex (reflex vertex 2)", "method A or B"]),
        (lambda s: s.replace("[[0, 0], [100, 0], [100, 60], [0, 60]]", "[[0, 0], [100, 60], [100, 0], [0, 60]]"),
         ["harbor.polygon is not a simple polygon"]),
        (lambda s: s + "\n[control]\nrate_hz = 3\n", ["control.rate_hz = 3", "whole number of steps"]),
        (lambda s: s + '\n[control]\nmode = "open_loop"\n', ["control.mode = 'open_loop'", "set a method"]),
        (lambda s: s + "\n[run]\nstep_s = -0.1\n", ["run.step_s must be positive"]),
        (lambda s: s + "\n[[obstacles]]\npolygon = [[90, 50], [120, 50], [120, 55]]\n",
         ["obstacles[0].polygon is not inside harbor.polygon"]),
        (lambda s: s + "\n[[obstacles]]\npolygon = [[38, 18], [42, 18], [42, 22], [38, 22]]\n",
         ["start.pose", "puts the hull on obstacles[0]"]),
        (lambda s: s + '\n[[obstacles]]\npolygon = [[10, 10], [12, 10], [12, 12]]\nkind = "moving"\n',
         ["obstacles[0] is 'moving' but has no velocity"]),
        (lambda s: s + "\n[harbor.extra]\n", ["unknown key 'harbor.extra'"]),
        (lambda s: s + "\nthis is not toml\n", ["not valid TOML"]),
    ],
)
def test_bad_scenarios_name_file_key_and_fix(tmp_path, edit, fragments):
    path = _write(tmp_path, edit(GOOD))
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    msg = str(err.value)
    assert str(path) in msg
    for f in fragments:
        assert f in msg, msg


def test_missing_file(tmp_path):
    with pytest.raises(ScenarioError, match="no such scenario file"):
        load_scenario(tmp_path / "nope.toml")


def test_scenario_error_is_a_value_error():
    assert issubclass(ScenarioError, ValueError)
