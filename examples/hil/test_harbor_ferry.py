"""Test your own plant: HarborFerry (this folder's FMU, mapped by harbor_ferry.toml) against Berth's docking
scenarios. Run from this folder or anywhere: `pytest examples/hil` (add `-n 2` to run scenarios side by side).

The plant is the session's (pytest.ini: `berth_plant = harbor_ferry.toml`; `--berth-plant OTHER.toml` swaps
it for a whole run). Each test runs one scenario to the end, in lockstep: deterministic, as fast as the machine
allows. A failing test keeps its run folder and prints the command that opens its recording.
"""
from __future__ import annotations

import berth
from berth.testing import assert_docked, assert_no_collision, assert_solves, plants_x_scenarios

SCENARIOS = berth.api.ROOT / "scenarios"
DOCKING = [SCENARIOS / "milliampere_open_harbor.toml", SCENARIOS / "milliampere_obstacles_closed_loop.toml"]


@plants_x_scenarios(scenarios=DOCKING)
def test_docks_without_touching_anything(berth_run, plant, scenario):
    result = berth_run(scenario, plant=plant)
    assert_no_collision(result)           # from the simulated hull, against land and every obstacle
    assert_docked(result, position_m=0.5, heading_deg=5.0)
    assert_solves(result, max_failures=0)


def test_docks_in_a_cross_current(berth_run):
    """The DP controller's integral action holds the ferry against a 0.2 m/s current setting onto the quay."""
    result = berth_run(DOCKING[0], current=(0.2, 200.0))
    assert_no_collision(result, margin_m=0.05)
    assert_docked(result)
