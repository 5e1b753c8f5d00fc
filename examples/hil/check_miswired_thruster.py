"""A deliberately failing example: HarborFerryMiswired has its aft thruster wired in reverse.

Not collected by `pytest examples/hil` (the name does not start with test_); run it on its own to see what the
test kit reports:

    pytest examples/hil/check_miswired_thruster.py

It fails with a message that says what went wrong and where (a collision with its time and place, or how far
from the dock the ferry ended and the last event that mattered), keeps the run folder, and prints the command
that opens the recording.
"""
from __future__ import annotations

from pathlib import Path

import berth
from berth.testing import assert_docked, assert_no_collision

HERE = Path(__file__).resolve().parent


def test_miswired_ferry_docks(berth_run):
    result = berth_run(berth.api.ROOT / "scenarios" / "milliampere_open_harbor.toml",
                       plant=HERE / "harbor_ferry_miswired.toml", max_time_s=300.0)
    assert_no_collision(result)
    assert_docked(result)
