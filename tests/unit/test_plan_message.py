"""Plans as messages: an OCP result becomes a Plan that crosses the bus unchanged."""
from __future__ import annotations

import numpy as np

from messages.codec import decode, encode
from messages.types import Plan
from planner.ocp.models import planning_model
from planner.ocp.problem import hold_plan
from planner.process import plan_message


def test_hold_plan_round_trips_as_a_message():
    model = planning_model("northern_clipper")
    x0 = np.array([10.0, 20.0, 0.5, 0.0, 0.0, 0.0, 0.1, -0.2])
    res = hold_plan(x0, 120.0, 12, model, t0=30.0)
    msg = plan_message(res, step=300, t=30.0, plan_id=4, method="direct", x0=x0, goal=(1.0, 2.0, 3.0),
                       stats={"solve_time_s": 0.0})
    back = decode(encode(msg), Plan, "berth/x/plan")
    assert back == msg
    assert back.times[0] == 30.0 and back.times[-1] == 150.0
    assert back.eta.shape == (13, 3) and back.commands.shape == (12, 5)
    assert back.command_names == ("f1", "f2", "f3", "alpha1", "alpha2")
    np.testing.assert_allclose(back.eta, np.tile(x0[:3], (13, 1)))
    np.testing.assert_allclose(back.commands[:, 3:], np.tile(x0[6:], (12, 1)))  # azimuths held
