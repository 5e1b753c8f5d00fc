"""Open loop: a failed solve must not leave the vessel coasting (issue 14). On the planner's stop-and-hold fallback
plan the controller brakes and holds that pose with DP; the next successful plan is replayed again."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from controller.process import ControllerLoop, is_fallback_hold
from messages.scenario import load_scenario
from messages.types import Plan, VesselState


def _loop() -> ControllerLoop:
    sc = load_scenario("scenarios/clipper_obstacles_open_loop.toml")
    assert sc.control.mode == "open_loop"
    return ControllerLoop(SimpleNamespace(scenario=sc, recorder=SimpleNamespace(flush_every_s=1e12)))


def _plan(loop, plan_id, status, success, fallback, commands, t0=0.0, pose=(300.0, 200.0, 0.0)):
    n = 10
    times = t0 + np.linspace(0.0, 100.0, n + 1)
    names = loop.params.commands
    return Plan(step=int(round(t0 * 10)), t=t0, plan_id=plan_id, method="B", status=status, success=success,
                times=times, eta=np.tile(pose, (n + 1, 1)), nu=np.zeros((n + 1, 3)), tau=np.zeros((n, 3)),
                commands=np.tile(commands, (n, 1)), command_names=tuple(names),
                stats={"fallback": fallback} if fallback else {})


def _state(step, eta, nu, extras):
    return VesselState(step=step, t=step * 0.1, eta=eta, nu=nu, extras=extras)


def test_fallback_plans_are_recognised():
    loop = _loop()
    assert is_fallback_hold(_plan(loop, 1, "hold", False, "hold", [0, 0, 0, 0, 0]))
    assert is_fallback_hold(_plan(loop, 1, "no_path", False, None, [0, 0, 0, 0, 0]))
    assert not is_fallback_hold(_plan(loop, 1, "kept_previous (infeasible)", False, "previous", [0, 0, 0, 0, 0]))
    assert not is_fallback_hold(_plan(loop, 1, "Solve_Succeeded", True, None, [0, 0, 0, 0, 0]))


def test_open_loop_brakes_on_a_hold_plan_and_replays_again_after():
    loop = _loop()
    extras = {"alpha1_actual": 0.0, "alpha2_actual": 0.0}
    moving = ((300.0, 200.0, 0.0), (3.4, 0.0, 0.0))  # 3.4 m/s ahead, as in the U-trap failure of issue 14
    replay = [1e5, 1e5, 0.0, 0.0, 0.0]
    loop.apply_plan(_plan(loop, 1, "Solve_Succeeded", True, None, replay))
    cmd = loop.on_state(_state(0, *moving, extras))
    assert cmd.source == "open_loop" and cmd.values["f1"] == 1e5

    loop.apply_plan(_plan(loop, 2, "hold", False, "hold", [0, 0, 0, 0, 0], t0=1.0))
    assert loop.holding and loop.fallback_holds == 1
    taus = []
    for k in range(10, 310, loop.every):  # the azimuths turn round first (rate-limited), then brake
        cmd = loop.on_state(_state(k, *moving, extras))
        assert cmd.source == "dp"
        taus.append(cmd.tau[0])
    assert min(taus) < -1e5, f"no braking force against the motion: surge tau in [{min(taus):.0f}, {max(taus):.0f}]"

    loop.apply_plan(_plan(loop, 3, "Solve_Succeeded", True, None, replay, t0=31.0))
    assert not loop.holding
    cmd = loop.on_state(_state(320, *moving, extras))
    assert cmd.source == "open_loop" and cmd.values["f1"] == 1e5
